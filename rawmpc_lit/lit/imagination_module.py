"""``ImaginationModule``: the MBRL baseline's actor-critic, trained inside the frozen world model
(paper Table 9, "Reinforcement Learning"; the training scheme is Dreamer's).

Start states are history windows of the world model's replay buffer, encoded by the frozen world
model. From each, the actor picks an action, the world model predicts the next state
(``WorldModel.imagine_step``), and so on for ``horizon`` steps. The reward of imagined step
``k`` is the planner's per-step cost term negated, ``D_k - sum_j lambda_j E_kj`` (Eq. 5-6, from
``planning.cost``, with the planner's event weights): progress towards the goal minus the
weighted predicted event probabilities. The critic regresses the lambda-returns of these
trajectories; the actor maximises them by backpropagation through the (frozen, differentiable)
world model, plus an entropy bonus.

No environment samples are drawn here: the sample budget is the world model's
(``train.budget``, spent by ``world_model_stage``); the actor-critic sees only imagined steps.

Adapted: Eq. 6's horizon weights ``eta_k`` become the discount ``gamma`` and a critic value
bootstraps the end of each imagined trajectory; no episode-end (continuation) model, since the
world model predicts events, not terminations. The reward stays the paper's term, read from
the uncalibrated event head, whatever ``planner.terminal_events`` and ``planner.calibrated_events``
say: those options are ours, for the predictive agents, and this baseline is the paper's. As in
DreamerV3, the actor's returns are divided by their running percentile spread; the critic's
output is scaled by the effective horizon ``1 / (1 - gamma)`` (it learns the return per step).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig
from torch.func import functional_call
from torch.utils.data import DataLoader

from rawmpc_lit.agents.mbrl import Actor, Critic
from rawmpc_lit.lit.interaction_data import WindowStream
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.cost import risk_aware_cost
from rawmpc_lit.planning.predictors import History
from rawmpc_lit.stages import make_logger, stage


def lambda_returns(
    rewards: torch.Tensor, values: torch.Tensor, gamma: float, lam: float
) -> torch.Tensor:
    """``R_k = r_k + gamma ((1 - lam) v_{k+1} + lam R_{k+1})`` with ``R_H = v_H``.

    ``rewards`` ``(B, H)`` (``r_k``: the step from state ``k`` to ``k + 1``), ``values``
    ``(B, H + 1)`` of states ``0..H`` -> ``(B, H)``.
    """
    horizon = rewards.shape[1]
    if values.shape[1] != horizon + 1:
        raise ValueError(f"{horizon} rewards need {horizon + 1} values, got {values.shape[1]}")
    following = values[:, -1]
    returns = []
    for k in reversed(range(horizon)):
        following = rewards[:, k] + gamma * ((1 - lam) * values[:, k + 1] + lam * following)
        returns.append(following)
    return torch.stack(returns[::-1], dim=1)


def to_current_frame(
    goal: torch.Tensor, position: torch.Tensor, heading_change: torch.Tensor
) -> torch.Tensor:
    """A goal ``(B, 2)`` in the start ego frame -> the frame of an ego at ``position`` ``(B, 2)``
    turned by ``heading_change`` ``(B,)`` (x forward, y right, as the ego vector's goal)."""
    delta = goal - position
    c, s = torch.cos(heading_change), torch.sin(heading_change)
    return torch.stack([delta[:, 0] * c + delta[:, 1] * s, -delta[:, 0] * s + delta[:, 1] * c], -1)


def imagine(
    world_model: WorldModel,
    actor: Actor,
    history: History,
    horizon: int,
    weights: Mapping[str, float],
) -> dict[str, torch.Tensor]:
    """Roll the actor out in the world model from the encoded ``history`` (batch ``B``).

    Returns ``state`` ``(B, H + 1, S, d)``, ``speed`` ``(B, H + 1)`` and ``goal``
    ``(B, H + 1, 2)`` (the actor's inputs at states ``0..H``; state 0 is the observed one),
    ``action`` ``(B, H, 3)``, ``log_prob`` ``(B, H)`` and ``reward`` ``(B, H)``.
    """
    with torch.no_grad():
        cache, state = world_model.encode_history(history.bev, history.ego, history.actions)
    first = cache.length // world_model.cfg.block_tokens if cache is not None else 0
    start_goal = history.ego[:, -1, 5:7]
    speed, goal = history.ego[:, -1, 0], start_goal
    scales = history.ego.new_tensor(world_model.cfg.ego_target_scales)
    out: dict[str, list[torch.Tensor]] = {
        key: [] for key in ("state", "speed", "goal", "action", "log_prob", "position", "events")
    }
    for k in range(horizon):
        for key, value in (("state", state), ("speed", speed), ("goal", goal)):
            out[key].append(value)
        policy = actor(state, speed, goal)
        action = policy.rsample()
        out["action"].append(action)
        out["log_prob"].append(policy.log_prob(action))
        state, cache = world_model.imagine_step(cache, state, action, first + k)
        decoded = world_model.decode(state, masks=False)
        ego = decoded.ego * scales
        speed, position = ego[:, 0], ego[:, 1:3]
        goal = to_current_frame(start_goal, position, ego[:, 3])
        out["position"].append(position)
        out["events"].append(torch.sigmoid(decoded.event_logits))
    for key, value in (("state", state), ("speed", speed), ("goal", goal)):
        out[key].append(value)
    trajectory = {key: torch.stack(values, dim=1) for key, values in out.items()}
    cost = risk_aware_cost(
        start_goal, trajectory.pop("position")[:, None], trajectory.pop("events")[:, None], weights
    )
    trajectory["reward"] = -sum(cost.per_step.values())[:, 0]
    return trajectory


RETURN_SCALE_DECAY = 0.99
"""EMA decay of the spread of the lambda-returns that the actor's objective is divided by."""


class ImaginationModule(L.LightningModule):
    """Batches are history windows (``h`` observed steps, as ``WindowStream`` gives them). One
    Adam optimiser over both networks: the actor's loss reaches only the actor (the critic's
    values in it are computed with detached parameters), the critic's only the critic.

    As in DreamerV3, the actor's returns are divided by ``max(1, S)``, ``S`` an EMA of their
    5-95 % percentile range, so that the entropy weight means the same whatever the scale of the
    rewards (metres of progress, event weights of tens).
    """

    def __init__(
        self,
        world_model: WorldModel,
        weights: Mapping[str, float],
        horizon: int,
        gamma: float = 0.95,
        lam: float = 0.95,
        entropy: float = 3e-4,
        hidden: int = 128,
        token_features: int = 8,
        lr_actor: float = 3e-4,
        lr_critic: float = 3e-4,
    ) -> None:
        super().__init__()
        if not 1 <= horizon <= world_model.cfg.max_horizon:
            raise ValueError(
                f"horizon must be in [1, {world_model.cfg.max_horizon}], got {horizon}"
            )
        self.save_hyperparameters(ignore=["world_model", "weights"])
        self.world_model = world_model.requires_grad_(False).eval()
        self.weights = dict(weights)
        sizes = (world_model.cfg.state_tokens, world_model.cfg.d_model, hidden, token_features)
        self.actor = Actor(*sizes)
        self.critic = Critic(*sizes, scale=1.0 / (1.0 - gamma))
        self.register_buffer("return_scale", torch.zeros(()))

    def train(self, mode: bool = True) -> ImaginationModule:
        """The world model stays in evaluation mode: it is frozen."""
        super().train(mode)
        self.world_model.eval()
        return self

    def losses(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The loss terms and statistics of one batch (and one update of ``return_scale``)."""
        hp = self.hparams
        history = History(batch["bev"], batch["ego"], batch["actions"])
        trajectory = imagine(self.world_model, self.actor, history, hp.horizon, self.weights)
        inputs = (trajectory["state"], trajectory["speed"], trajectory["goal"])
        frozen = {name: p.detach() for name, p in self.critic.named_parameters()}
        values = functional_call(self.critic, frozen, inputs)
        returns = lambda_returns(trajectory["reward"], values, hp.gamma, hp.lam)
        spread = torch.quantile(returns.detach(), 0.95) - torch.quantile(returns.detach(), 0.05)
        self.return_scale.lerp_(spread, 1.0 - RETURN_SCALE_DECAY)
        entropy = -trajectory["log_prob"].mean()
        actor_loss = -(returns / self.return_scale.clamp(min=1.0)).mean() - hp.entropy * entropy
        predicted = self.critic(*(x[:, :-1].detach() for x in inputs))
        critic_loss = 0.5 * (predicted - returns.detach()).pow(2).mean()
        return {
            "total": actor_loss + critic_loss,
            "actor": actor_loss,
            "critic": critic_loss,
            "return": returns.mean().detach(),
            "reward": trajectory["reward"].mean().detach(),
            "entropy": entropy.detach(),
            "throttle": trajectory["action"][..., 1].mean().detach(),
        }

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        losses = self.losses(batch)
        size = batch["ego"].shape[0]
        for name, value in losses.items():
            self.log(f"mbrl/{name}", value, batch_size=size, prog_bar=name == "return")
        return losses["total"]

    def configure_optimizers(self) -> Any:
        hp = self.hparams
        return torch.optim.Adam(
            [
                {"params": self.actor.parameters(), "lr": hp.lr_actor},
                {"params": self.critic.parameters(), "lr": hp.lr_critic},
            ]
        )


@stage(
    "agent",
    "planner.horizon",
    "planner.event_weights",
    "train.batch_size",
    "trainer.accelerator",
    "trainer.devices",
    "seed",
)
def train_mbrl(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The MBRL stage: the actor-critic in the imagination of the run's frozen world model.

    ``cfg.agent.steps`` optimisation steps (``conf/agent/mbrl.yaml`` takes them from the scale
    preset's ``imagination.steps``), each on ``cfg.agent.batch_size`` start states imagined
    ``cfg.planner.horizon`` steps ahead. Writes ``run_dir/mbrl.ckpt``.
    """
    a = cfg.agent
    run_dir = Path(run_dir)
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    module = ImaginationModule(
        world_model,
        cfg.planner.event_weights,
        horizon=cfg.planner.horizon,
        gamma=a.gamma,
        lam=a.lam,
        entropy=a.entropy,
        hidden=a.hidden,
        token_features=a.token_features,
        lr_actor=a.lr_actor,
        lr_critic=a.lr_critic,
    )
    buffer = ReplayBuffer.load(run_dir / "buffer.npz")
    h = world_model.cfg.history
    stream = WindowStream(buffer, a.batch_size, h, a.steps, cfg.seed, padded_history=h)
    trainer = L.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=cfg.trainer.devices,
        max_steps=a.steps,
        gradient_clip_val=a.grad_clip,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "mbrl"),
        enable_checkpointing=False,
        enable_model_summary=False,
    )
    trainer.fit(module, DataLoader(stream, batch_size=None))
    trainer.save_checkpoint(run_dir / "mbrl.ckpt")
    last = trainer.callback_metrics
    return {
        "steps": a.steps,
        "imagined_steps": a.steps * a.batch_size * cfg.planner.horizon,
        "return": float(last["mbrl/return"]),
    }
