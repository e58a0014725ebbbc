"""``python -m rawmpc_lit.explain agent=rawmpc explain.scenario=<name> explain.step=<k>``.

Drives one held-out route with a planning agent (one with a ``controller``: ``rawmpc``,
``rawmpc_nowarmup``, ``oracle``) and writes ``reports/figures/explain_<agent>_<scenario>_<seed>
.png`` (the decision at ``explain.step`` as in the paper's Fig. 6: candidates by cost, predicted
segmentation of the chosen and a rejected candidate, the cost by term) and ``.gif`` (the route with
the chosen plan drawn at every step).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import get_type_hints

import hydra
from omegaconf import DictConfig

from rawmpc_lit.env import make_env
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.eval import figures
from rawmpc_lit.eval.runner import build_agent, scenario_config
from rawmpc_lit.evaluate import trained_run
from rawmpc_lit.paths import CONFIG_DIR

log = logging.getLogger(__name__)


def require_planning(cfg: DictConfig, agent: object | None = None) -> None:
    """Stop unless the agent plans (has a ``controller``): before any training, from the class
    ``agent.build`` is annotated to return, and once built, from the agent itself (a builder
    without a return annotation)."""
    if agent is None:
        built = get_type_hints(hydra.utils.get_method(cfg.agent.build)).get("return")
        plans = built is None or "controller" in get_type_hints(built)
    else:
        plans = getattr(agent, "controller", None) is not None
    if not plans:
        raise ValueError(f"agent {cfg.agent.name!r} does not plan; explain needs a planning agent")


def explain(cfg: DictConfig) -> tuple[Path, Path]:
    e = cfg.explain
    node = scenario_config(cfg, e.scenario)  # a misspelt scenario stops here, before any training
    require_planning(cfg)
    agent = build_agent(cfg, trained_run(cfg), e.route_seed)
    require_planning(cfg, agent)
    controller = agent.controller
    if hasattr(controller.predictor, "masks"):
        controller.predictor.masks = True  # decode the predicted segmentation too
    env = make_env(node["id"], {**node["config"], **agent.env_config})
    spec = RasterSpec.from_config(node["config"]["observation"])
    obs, info = env.reset(seed=e.route_seed)
    agent.reset(env.unwrapped)
    bevs, trajectories, figure = [], [], None
    stem = Path(cfg.explain.out_dir) / f"explain_{cfg.agent.name}_{e.scenario}_{e.route_seed}"
    for step in range(e.max_steps):
        action = agent.act(obs, info)
        plan = agent.last_plan
        bevs.append(obs["bev"])
        trajectories.append(plan.prediction.displacement[0, plan.index[0]].numpy())
        if step == e.step:
            title = f"{cfg.agent.name} on {e.scenario} (route {e.route_seed}), step {step}"
            figure = figures.plan_figure(obs["bev"], plan, spec, stem.with_suffix(".png"), title)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    if figure is None:
        raise ValueError(f"the route ended after {len(bevs)} steps, before explain.step={e.step}")
    gif = figures.route_gif(bevs, trajectories, spec, stem.with_suffix(".gif"))
    return figure, gif


@hydra.main(config_path=str(CONFIG_DIR), config_name="explain", version_base="1.3")
def main(cfg: DictConfig) -> None:
    figure, gif = explain(cfg)
    log.info("wrote %s and %s", figure, gif)


if __name__ == "__main__":
    main()
