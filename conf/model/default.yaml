# The world model (paper Sec. 3.1). Sizes come from the scale preset (conf/scale/).
history: 5              # observed steps the model conditions on
max_horizon: 16
ego_tokens: 4
action_tokens: 3
semantic_guidance: true # Eq. 4 fusion of the segmentation logits into the event decoder
seg_decoder: true       # the segmentation branch and its loss (Table 4)
ema_decay: 0.99         # target encoder of L_world
