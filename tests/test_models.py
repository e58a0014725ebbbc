"""World model: shapes at every scale, gradients, guidance switch, batched = single, overfitting."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from helpers import SCALES, crash_windows, preset

from rawmpc_lit.env import EVENT_TYPES, SEG_CLASSES
from rawmpc_lit.models import WorldModel, WorldModelConfig, world_model_losses
from rawmpc_lit.models.encoders import ActionEncoder
from rawmpc_lit.models.transformer import block_causal_mask
from rawmpc_lit.models.world_model import (
    RESIDUAL_INIT_SCALE,
    balanced_event_weights,
    class_balanced_weights,
    ego_frame_targets,
    segmentation_loss,
)


def random_batch(cfg, batch: int = 1, horizon: int = 2) -> dict[str, torch.Tensor]:
    steps = cfg.history + horizon
    g = torch.Generator().manual_seed(0)
    return {
        "bev": torch.rand(batch, steps, cfg.bev_channels, 64, 64, generator=g),
        "seg": torch.randint(0, len(SEG_CLASSES), (batch, steps, 64, 64), generator=g),
        "ego": torch.randn(batch, steps, 7, generator=g),
        "events": torch.randint(0, 2, (batch, steps, len(EVENT_TYPES)), generator=g).float(),
        "actions": torch.rand(batch, steps - 1, 3, generator=g),
    }


@pytest.mark.parametrize("scale", SCALES)
def test_shapes_for_every_scale(scale: str) -> None:
    cfg = preset(scale)
    model = WorldModel(cfg)
    batch = random_batch(cfg)
    cache, state = model.encode_history(
        batch["bev"][:, :5], batch["ego"][:, :5], batch["actions"][:, :4]
    )
    assert state.shape == (1, cfg.state_tokens, cfg.d_model)
    assert cache.length == (cfg.history - 1) * cfg.block_tokens
    states = model.rollout(cache, state, torch.rand(1, 3, 2, 3))
    assert states.shape == (1, 3, 2, cfg.state_tokens, cfg.d_model)
    decoded = model.decode(states)
    assert decoded.event_logits.shape == (1, 3, 2, len(EVENT_TYPES))
    assert decoded.ego.shape == (1, 3, 2, 4)
    assert decoded.z_c.shape == (1, 3, 2, len(SEG_CLASSES), cfg.visual_tokens)
    assert decoded.seg_logits.shape == (1, 3, 2, len(SEG_CLASSES), 64, 64)
    losses, _ = world_model_losses(model, batch)
    assert torch.isfinite(losses["total"])
    assert {"world", "ego", "event", "seg_ce", "seg_focal", "seg_dice"} <= set(losses)


def test_balanced_event_weights_known_answers() -> None:
    positives = torch.tensor([2.0, 0.0, 10.0, 60.0])
    steps = torch.tensor(100.0)
    expected = torch.tensor([49.0, 100.0, 9.0, 1.0])  # 98/2, none yet, 90/10, 40/60 below 1
    torch.testing.assert_close(balanced_event_weights(positives, steps, 100.0), expected)
    capped = balanced_event_weights(positives, steps, 20.0)
    torch.testing.assert_close(capped, torch.tensor([20.0, 20.0, 9.0, 1.0]))
    with pytest.raises(ValueError, match="max_weight"):
        balanced_event_weights(positives, steps, 0.5)


def test_balanced_weights_make_the_base_rate_read_as_even() -> None:
    """At 5 % positives, plain BCE of a constant prediction is stationary at the base rate; with
    the balanced weight (95 / 5 = 19) it is stationary at 0.5."""
    target = torch.zeros(200)
    target[:10] = 1.0
    weight = balanced_event_weights(target.sum()[None], torch.tensor(200.0), 100.0)
    torch.testing.assert_close(weight, torch.tensor([19.0]))
    for pos_weight, stationary in ((None, 0.05), (weight, 0.5)):
        logit = torch.logit(torch.tensor([stationary])).requires_grad_()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(
            logit.expand(200), target, pos_weight=pos_weight
        )
        (grad,) = torch.autograd.grad(loss, logit)
        assert abs(grad.item()) < 1e-6


def test_event_pos_weight_weighs_each_types_positive_steps() -> None:
    """Weights 2 / 3 / 5 / 7 per event type; only the third type happens, at every step: L_event
    is the mean over steps and types of 5 * softplus(-x) there and softplus(x) elsewhere (the
    predicted steps only: the returned decoding has no others)."""
    cfg = preset("smoke", decode_observed=False)
    model = WorldModel(cfg)
    weight = torch.tensor([2.0, 3.0, 5.0, 7.0])
    batch = random_batch(cfg, batch=2, horizon=3)
    batch["events"].zero_()
    batch["events"][..., 2] = 1.0
    torch.manual_seed(0)
    plain, _ = world_model_losses(model, batch)
    torch.manual_seed(0)
    weighted, decoded = world_model_losses(model, batch, weight)
    x = decoded.event_logits
    softplus = torch.nn.functional.softplus
    expected = torch.cat(
        [softplus(x[..., :2]), 5 * softplus(-x[..., 2:3]), softplus(x[..., 3:])], -1
    )
    assert weighted["event"].item() == pytest.approx(expected.mean().item(), rel=1e-5)
    assert weighted["event"].item() > plain["event"].item()
    for term in ("world", "ego", "seg"):
        assert weighted[term].item() == pytest.approx(plain[term].item(), rel=1e-6)


@pytest.mark.parametrize("decode_observed", [True, False])
def test_decode_observed_adds_the_current_frame_to_the_decoders_losses(
    decode_observed: bool,
) -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke", decode_observed=decode_observed))
    batch = random_batch(model.cfg, batch=2, horizon=3)
    now = model.cfg.history - 1
    changed = {k: v.clone() for k, v in batch.items()}
    changed["seg"][:, now] = (changed["seg"][:, now] + 1) % len(SEG_CLASSES)
    changed["events"][:, now] = 1 - changed["events"][:, now]
    with torch.no_grad():
        a, decoded = world_model_losses(model, batch)
        b, _ = world_model_losses(model, changed)
        h = model.cfg.history
        cache, state = model.encode_history(
            batch["bev"][:, :h], batch["ego"][:, :h], batch["actions"][:, : h - 1]
        )
        predicted = model.rollout(cache, state, batch["actions"][:, None, h - 1 :])[:, 0]
        expected = model.decode(predicted)
    for name in ("event_logits", "ego", "z_c", "seg_logits"):  # returned: the predicted steps
        torch.testing.assert_close(getattr(decoded, name), getattr(expected, name), msg=name)
    for term in ("seg", "event"):
        assert (a[term] != b[term]).item() == decode_observed, term
    torch.testing.assert_close(a["world"], b["world"])  # the current frame is no target of it


def test_class_balanced_weights_known_answers() -> None:
    counts = torch.tensor([3, 1, 0])  # shares 3/4 and 1/4; class 2 absent
    weights = class_balanced_weights(counts)
    torch.testing.assert_close(weights, torch.tensor([(4 / 3) ** 0.5, 2.0, 0.0]))


def test_class_balance_weighs_a_missed_rare_class_up() -> None:
    seg = torch.zeros(1, 8, 8, dtype=torch.long)
    seg[0, :2, :2] = 1  # a rare class: 4 of 64 cells
    logits = torch.zeros(1, 3, 8, 8)
    logits[:, 0] = 4.0  # confident in the common class everywhere: the rare cells are missed
    plain = segmentation_loss(logits, seg)
    balanced = segmentation_loss(logits, seg, class_balance=True)
    ce = F.cross_entropy(logits, seg, reduction="none")[0]
    w = torch.where(seg[0] == 1, 4.0, (64 / 60) ** 0.5)
    torch.testing.assert_close(balanced["seg_ce"], (w * ce).sum() / w.sum())
    assert balanced["seg_ce"] > 2 * plain["seg_ce"]
    for term in ("seg_focal", "seg_dice"):  # only L_cls is weighed
        torch.testing.assert_close(balanced[term], plain[term])
    uniform = torch.zeros(1, 3, 8, 8)  # the weights are normalised: chance stays log(C)
    torch.testing.assert_close(
        segmentation_loss(uniform, seg, class_balance=True)["seg_ce"], torch.log(torch.tensor(3.0))
    )


@pytest.mark.parametrize("seg_decoder", [True, False])
def test_every_parameter_receives_gradient(seg_decoder: bool) -> None:
    cfg = preset("smoke", seg_decoder=seg_decoder)
    model = WorldModel(cfg)
    losses, _ = world_model_losses(model, random_batch(cfg, batch=2, horizon=3))
    losses["total"].backward()
    trainable = {n: p for n, p in model.named_parameters() if p.requires_grad}
    starved = [n for n, p in trainable.items() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not starved
    assert all(not p.requires_grad for p in model.target_encoder.parameters())
    assert (model.seg_decoder is None) == (not seg_decoder)
    assert ("seg" in losses) == seg_decoder


def test_switching_off_semantic_guidance_changes_only_the_event_decoders_input() -> None:
    torch.manual_seed(0)
    on = WorldModel(preset("smoke", semantic_guidance=True))
    off = WorldModel(preset("smoke", semantic_guidance=False))
    off.load_state_dict(on.state_dict())  # same parameters: the switch adds or removes none
    states = torch.randn(3, on.cfg.state_tokens, on.cfg.d_model)
    a, b = on.decode(states, explain=True), off.decode(states, explain=True)
    torch.testing.assert_close(a.z_c, b.z_c)
    torch.testing.assert_close(a.seg_logits, b.seg_logits)
    torch.testing.assert_close(a.ego, b.ego)
    alpha = len(EVENT_TYPES)
    torch.testing.assert_close(a.fusion_input[:, :alpha], b.fusion_input[:, :alpha])  # Z_e
    assert not b.fusion_input[:, alpha:].any()  # no guidance: the Z_c maps are zeros
    visual = on.cfg.visual_tokens
    torch.testing.assert_close(a.fusion_input[:, alpha:, :visual], a.z_c)  # pad(Z_c)
    assert not a.fusion_input[:, alpha:, visual:].any()  # zero-padded over the ego tokens
    assert not torch.allclose(a.event_logits, b.event_logits)


def test_batched_rollout_equals_single_rollouts() -> None:
    torch.manual_seed(0)
    cfg = preset("smoke")
    model = WorldModel(cfg).eval()
    batch = random_batch(cfg, horizon=0)
    plans = torch.rand(1, 4, 6, 3)
    with torch.no_grad():
        together = model.predict(batch["bev"], batch["ego"], batch["actions"], plans)
        for n in range(4):
            alone = model.predict(batch["bev"], batch["ego"], batch["actions"], plans[:, n : n + 1])
            torch.testing.assert_close(
                together.events[:, n : n + 1], alone.events, atol=1e-5, rtol=1e-5
            )
            torch.testing.assert_close(
                together.displacement[:, n : n + 1], alone.displacement, atol=1e-4, rtol=1e-4
            )


def test_rollout_does_not_depend_on_later_actions() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    model.next_state.reset_parameters()  # full-size steps, as trained ones: actions show
    batch = random_batch(model.cfg, horizon=0)
    plans = torch.rand(1, 1, 5, 3)
    changed = plans.clone()
    changed[:, :, 3:] = 1 - changed[:, :, 3:]
    with torch.no_grad():
        a = model.predict(batch["bev"], batch["ego"], batch["actions"], plans)
        b = model.predict(batch["bev"], batch["ego"], batch["actions"], changed)
    torch.testing.assert_close(a.events[:, :, :3], b.events[:, :, :3])  # causal in time
    assert not torch.allclose(a.events[:, :, 3:], b.events[:, :, 3:])


def test_untrained_residual_dynamics_hold_the_current_state() -> None:
    """Built from the same seed, the two models differ only in the next-state projection: the
    residual one's weights are the plain one's times ``RESIDUAL_INIT_SCALE`` and its bias is
    zero, so its first step adds exactly that share of the plain step (less the bias) to the
    current state, where the plain model replaces the state altogether."""
    models = {}
    for residual in (True, False):
        torch.manual_seed(0)
        models[residual] = WorldModel(preset("smoke", residual_dynamics=residual)).eval()
    batch, plans = random_batch(models[True].cfg, horizon=0), torch.rand(1, 3, 6, 3)
    start, first = {}, {}
    with torch.no_grad():
        for residual, model in models.items():
            cache, state = model.encode_history(batch["bev"], batch["ego"], batch["actions"])
            states = model.rollout(cache, state, plans)
            start[residual], first[residual] = state, states[:, :, 0]
            drift = (states - state[:, None, None]).norm(dim=(-2, -1)) / state.norm()
            if residual:
                assert 0 < drift.min() and drift.max() < 0.1
            else:  # a fresh projection: the next state is nothing like the current one
                assert drift.min() > 0.5
    torch.testing.assert_close(start[True], start[False])  # the same encoder
    plain_step = first[False] - models[False].next_state.bias
    torch.testing.assert_close(first[True] - start[True][:, None], RESIDUAL_INIT_SCALE * plain_step)


def test_block_causal_mask_with_context_window() -> None:
    mask = block_causal_mask(tokens=6, block=2, past=4, context=2, device=torch.device("cpu"))
    # Blocks: cached 0, 1; new 2, 3, 4. Each new block sees itself and the one before.
    expected_blocks = {2: {1, 2}, 3: {2, 3}, 4: {3, 4}}
    for q in range(6):
        seen = {k // 2 for k in range(10) if mask[q, k]}
        assert seen == expected_blocks[q // 2 + 2]


def test_horizon_beyond_the_model_is_rejected() -> None:
    model = WorldModel(preset("smoke", max_horizon=3))
    with pytest.raises(ValueError, match="max_horizon"):
        model.rollout(
            None, torch.zeros(1, model.cfg.state_tokens, model.cfg.d_model), torch.rand(1, 1, 4, 3)
        )


def test_masked_future_steps_are_left_out_of_every_loss() -> None:
    """A window whose last step is masked scores as the same window cut one step shorter,
    whatever the masked step holds."""
    cfg = preset("smoke")
    model = WorldModel(cfg)
    batch = random_batch(cfg, batch=2, horizon=3)
    batch["mask"] = torch.ones(2, cfg.history + 3, dtype=torch.bool)
    batch["mask"][:, -1] = False
    shorter = {k: v[:, :-1] for k, v in batch.items() if k != "mask"}
    altered = dict(batch)
    for key in ("bev", "ego", "events"):
        altered[key] = batch[key].clone()
        altered[key][:, -1] = torch.rand_like(batch[key][:, -1])
    altered["seg"] = batch["seg"].clone()
    altered["seg"][:, -1] = 0
    with torch.no_grad():
        reference, _ = world_model_losses(model, shorter)
        for candidate in (batch, altered):
            losses, _ = world_model_losses(model, candidate)
            for name, value in reference.items():
                torch.testing.assert_close(losses[name], value, msg=name)


def test_tiny_model_overfits_a_tiny_batch() -> None:
    torch.manual_seed(0)
    windows = crash_windows()
    batch = {k: v[-4:] for k, v in windows.items()}  # the last window holds the collision
    assert batch["events"][:, -1, EVENT_TYPES.index("collision_vehicle")].any()
    model = WorldModel(preset("smoke"))
    # 1e-3: at 3e-3 Adam spikes now and then (the loss jumps 5x for a few steps), and whether a
    # spike falls on the last step is luck.
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    first = None
    for _ in range(400):
        losses, _ = world_model_losses(model, batch)
        if first is None:
            first = {k: float(v.detach()) for k, v in losses.items()}
        optimizer.zero_grad()
        losses["total"].backward()
        optimizer.step()
        model.update_target()
    with torch.no_grad():
        final, _ = world_model_losses(model, batch)
    # The untrained residual rollout holds the current state, so L_world starts at what holding
    # it scores; the rest start at an untrained decoder's loss.
    for name, share in (("world", 0.25), ("ego", 0.1), ("event", 0.1), ("seg", 0.1)):
        assert float(final[name]) <= share * first[name], (name, first[name], float(final[name]))


@pytest.mark.parametrize("scale", SCALES)
def test_model_and_scale_configs_compose_into_a_world_model_config(scale: str) -> None:
    from omegaconf import OmegaConf

    from rawmpc_lit.models import WorldModelConfig
    from rawmpc_lit.paths import CONFIG_DIR

    merged = OmegaConf.merge(
        OmegaConf.load(CONFIG_DIR / "model" / "default.yaml"),
        OmegaConf.load(CONFIG_DIR / "scale" / f"{scale}.yaml").model,
    )
    cfg = WorldModelConfig(**OmegaConf.to_container(merged))
    assert cfg.history == 5 and cfg.semantic_guidance and cfg.seg_decoder


def test_the_action_encoder_reads_steer_in_units_of_steer_scale() -> None:
    torch.manual_seed(0)
    plain = ActionEncoder(preset("smoke", steer_scale=1.0))
    scaled = ActionEncoder(preset("smoke", steer_scale=0.05))
    scaled.load_state_dict(plain.state_dict())  # the scale is no weight: old checkpoints load
    action = torch.tensor([[0.04, 0.3, 0.0], [-0.1, 0.0, 0.6]])
    torch.testing.assert_close(scaled(action), plain(action * torch.tensor([20.0, 1.0, 1.0])))


def test_ego_targets_in_the_current_ego_frame_known_answer() -> None:
    # Heading north (pi/2): 10 m north and 1 m west is 10 m forward and 1 m to the right...
    now = torch.tensor([[20.0, 0.0, 0.0, torch.pi / 2, 0.0, 0.0, 0.0]])
    future = torch.tensor([[[25.0, -1.0, 10.0, torch.pi / 2 + 0.1, 0.0, 0.0, 0.0]]])
    torch.testing.assert_close(ego_frame_targets(now, future), torch.tensor([[[25, 10, 1, 0.1]]]))
    # ... and each target is divided by its scale.
    torch.testing.assert_close(
        ego_frame_targets(now, future, (30.0, 50.0, 2.0, 0.1)),
        torch.tensor([[[25 / 30, 0.2, 0.5, 1.0]]]),
    )


def test_the_predicted_ego_state_is_decoded_in_the_configs_units() -> None:
    torch.manual_seed(0)
    base = WorldModel(preset("smoke", ego_target_scales=(30.0, 50.0, 10.0, 1.0))).eval()
    other = WorldModel(preset("smoke", ego_target_scales=(60.0, 25.0, 4.0, 0.5))).eval()
    other.load_state_dict(base.state_dict())
    h = base.cfg.history
    inputs = (torch.rand(1, h, base.cfg.bev_channels, 64, 64), torch.randn(1, h, 7))
    inputs += (torch.rand(1, h - 1, 3), torch.rand(1, 3, 4, 3))
    with torch.no_grad():
        a, b = base.predict(*inputs), other.predict(*inputs)
    torch.testing.assert_close(b.speed, 2.0 * a.speed)
    torch.testing.assert_close(b.displacement, a.displacement * torch.tensor([0.5, 0.4]))
    torch.testing.assert_close(b.heading_change, 0.5 * a.heading_change)
    torch.testing.assert_close(b.events, a.events)


@pytest.mark.parametrize(
    "bad",
    [
        {"steer_scale": 0.0},
        {"ego_target_scales": (30.0, 50.0, 2.0)},
        {"ego_target_scales": (30.0, 50.0, 2.0, -1.0)},
    ],
)
def test_bad_action_or_ego_scales_are_rejected(bad: dict) -> None:
    with pytest.raises(ValueError, match=r"steer_scale|ego_target_scales"):
        WorldModelConfig(**bad)
