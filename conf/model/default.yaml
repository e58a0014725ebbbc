# The world model (paper Sec. 3.1). Sizes come from the scale preset (conf/scale/).
history: 5              # observed steps the model conditions on
max_horizon: 16
ego_tokens: 4
action_tokens: 3
steer_scale: 0.05       # the action encoder reads steer / steer_scale (lane changes steer 0.04-0.12)
ego_target_scales: [30.0, 50.0, 2.0, 0.1]  # L_ego's units: speed [m/s], dx, dy [m], heading change [rad]
semantic_guidance: true # Eq. 4 fusion of the segmentation logits into the event decoder
seg_decoder: true       # the segmentation branch and its loss (Table 4)
decode_observed: true   # the decoders also learn from the encoded current frame (step 0)
seg_class_balance: true # L_cls weighs each class by 1/sqrt(its share of the cells)
ema_decay: 0.99         # target encoder of L_world
residual_dynamics: true # each rollout step predicts the change of the state tokens
