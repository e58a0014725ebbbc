"""``python -m rawmpc_lit.eval.selection --run DIR [DIR ...]``: does the world model's argmin pick
the safer candidate?

An open-loop check of the selection (Eq. 1) against the simulator, on the states RaWMPC itself
visits. The run's RaWMPC agent drives held-out routes (seeds ``eval.first_seed`` onwards) of its
training scenario, or of the ``--scenario`` ones (seen through the run's sensor, as in the
benchmark); at every ``--every``-th step the state's candidates, from two sources, are scored
twice:

- by the world model: Eq. 6's cost, exactly as the planner computes it, and its collision terms
  (``sum_k eta_k lambda_j E_kj`` over the two collision events: the predicted collision risk);
- by the simulator: each candidate rolled out in its own copy of the scenario (the oracle
  planner's ``OraclePredictor``), for whether it collides (vehicle or static) within ``H`` steps
  and for the same cost on what really happens.

The two sources are the proposer's ``N`` proposals (``proposals``) and ``N`` random smooth
candidates (``random``, the interaction sampler's); ``both`` is the two together, ``2N``
candidates whose first is the first proposal. Per source, over the probed states:

- ``collision_rate``: the share of its candidates that collide;
- ``any_collision_free``: the share of states with a candidate that does not collide (1 − the
  share whose every candidate collides; it may leave the road or stop);
- ``missed_escape``: of those states, the share whose world-model least-cost candidate collides
  (NaN without any);
- ``first_collides``: the share of states whose first candidate collides (for ``proposals``,
  what "the proposer alone" executes);
- ``argmin_collides``: the share of states whose world-model least-cost candidate collides (what
  RaWMPC, or the random-candidate agent, executes);
- ``oracle_argmin_collides``: the same for the simulator's least-cost candidate (the best that a
  selection by this cost could do);
- ``risk_auroc`` and ``cost_auroc``: within a state, the chance that a colliding candidate has a
  higher predicted collision risk, or cost, than a non-colliding one (ties half), pooled over the
  pairs of every state that has both (NaN without any); 0.5 cannot tell them apart;
- ``mixed_states``: how many probed states have both colliding and non-colliding candidates
  (only those can tell a good selection from a bad one);
- ``forward_corr`` and ``lateral_corr``: within a state, the correlation across its candidates of
  the ego displacement ``H`` steps ahead that the world model predicts with the simulator's
  (forward and sideways, in the current ego frame), averaged over the states; ``forward_spread``
  and ``lateral_spread`` the standard deviation of the predicted displacement across a state's
  candidates [m], ``*_spread_sim`` the simulator's: does the world model see what each
  candidate's actions do?

With ``--proposer-of DIR [DIR ...]`` (ours; one per ``--run``) a third source,
``other_proposals``, holds the proposals of another training's proposer in the same states (its
``N``, then the stop candidate as the run's own; ``agents.loading.proposal_source``). It is
distilled from another world model's judgement, so it tells whether the world model ranks a
proposer's candidates worse when that proposer learned from its own ranking (its blind spots).

The states are the same for every source, so each difference (``argmin_collides`` against
``first_collides``) is paired. ``--weight NAME=VALUE`` changes an event's ``lambda_j`` in the cost
the candidates are scored with (the world model's and the simulator's alike), not in the agent's
own planner: the states visited stay the same, so the weights can be compared on them. With
several runs (training seeds), the mean and the 95 % t-interval over them are printed too.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from rawmpc_lit.agents.loading import proposal_source, rawmpc_agent
from rawmpc_lit.agents.rawmpc import PlanningAgent, Proposals, random_proposals
from rawmpc_lit.env import make_env_from_cfg
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.eval.metrics import mean_ci
from rawmpc_lit.eval.runner import scenario_config
from rawmpc_lit.paths import missing_files
from rawmpc_lit.planning.controller import PredictiveController
from rawmpc_lit.planning.cost import CostBreakdown
from rawmpc_lit.planning.predictors import OraclePredictor
from rawmpc_lit.planning.settings import planner_settings

SOURCES = ("proposals", "random", "both")
"""The sources every probe holds; ``OTHER`` joins them with ``--proposer-of``."""
OTHER = "other_proposals"
COLLISIONS = ("collision_vehicle", "collision_static")
COLLISION_COLUMNS = [EVENT_TYPES.index(name) for name in COLLISIONS]
AXES = ("forward", "lateral")
"""The components of a displacement."""
UNBOUNDED = ("mixed_states", "states", *(f"{a}_spread{s}" for a in AXES for s in ("", "_sim")))
"""The metrics that are counts of states or spreads in metres."""
CORRELATIONS = tuple(f"{a}_corr" for a in AXES)
"""The metrics in [-1, 1] (every other one is a share or an AUROC, in [0, 1])."""


class Probe(NamedTuple):
    """The candidates of ``S`` probed states (or one), ``M`` each."""

    predicted: CostBreakdown
    """The world model's cost, ``(S, M)``."""
    true: CostBreakdown
    """The simulator's."""
    collides: np.ndarray
    """``(S, M)`` (one state: ``(M,)``) whether each candidate collides within ``H``."""
    predicted_end: np.ndarray
    """``(S, M, 2)`` (one state: ``(M, 2)``) the world model's ego displacement at ``H``."""
    true_end: np.ndarray
    """The simulator's."""


def within_state_auroc(scores: np.ndarray, collides: np.ndarray) -> float:
    """The chance that a colliding candidate scores above a non-colliding one of the same state
    (ties half), pooled over the pairs of every state: ``scores``, ``collides`` ``(S, M)``."""
    wins = pairs = 0.0
    for score, bad in zip(scores, collides, strict=True):
        high, low = score[bad], score[~bad]
        if not (len(high) and len(low)):
            continue
        diff = high[:, None] - low[None, :]
        wins += (diff > 0).sum() + 0.5 * (diff == 0).sum()
        pairs += diff.size
    return float(wins / pairs) if pairs else float("nan")


def within_state_corr(predicted: np.ndarray, true: np.ndarray) -> float:
    """The correlation of ``predicted`` and ``true`` ``(S, M)`` across each state's candidates,
    averaged over the states where both vary (NaN if there is none)."""
    p = predicted - predicted.mean(axis=1, keepdims=True)
    t = true - true.mean(axis=1, keepdims=True)
    norm = np.sqrt((p * p).sum(axis=1) * (t * t).sum(axis=1))
    varies = norm > 1e-12
    return float(((p * t).sum(axis=1)[varies] / norm[varies]).mean()) if varies.any() else np.nan


def collision_risk(cost: CostBreakdown) -> torch.Tensor:
    """The collision terms of a cost, ``(B, N)``."""
    return sum(cost.terms[name] for name in COLLISIONS)


def source_scores(probe: Probe) -> dict[str, float]:
    """The metrics of one source from the ``probe`` of its candidates in ``S`` states."""
    predicted, true, collides = probe.predicted, probe.true, probe.collides
    states = np.arange(len(collides))
    argmin = predicted.total.argmin(dim=1).numpy()
    oracle = true.total.argmin(dim=1).numpy()
    mixed = collides.any(axis=1) & ~collides.all(axis=1)
    chosen, escapable = collides[states, argmin], ~collides.all(axis=1)
    motion = {}
    for i, axis in enumerate(AXES):
        wm, sim = probe.predicted_end[..., i], probe.true_end[..., i]
        motion[f"{axis}_corr"] = within_state_corr(wm, sim)
        motion[f"{axis}_spread"] = float(wm.std(axis=1).mean())
        motion[f"{axis}_spread_sim"] = float(sim.std(axis=1).mean())
    return {
        "collision_rate": float(collides.mean()),
        "any_collision_free": float(escapable.mean()),
        "missed_escape": float(chosen[escapable].mean()) if escapable.any() else float("nan"),
        "first_collides": float(collides[:, 0].mean()),
        "argmin_collides": float(chosen.mean()),
        "oracle_argmin_collides": float(collides[states, oracle].mean()),
        "risk_auroc": within_state_auroc(collision_risk(predicted).numpy(), collides),
        "cost_auroc": within_state_auroc(predicted.total.numpy(), collides),
        "mixed_states": float(mixed.sum()),
        "states": float(len(collides)),
        **motion,
    }


def probe_state(
    agent: PlanningAgent,
    env,
    candidates: torch.Tensor,
    weights: Mapping[str, float],
    terminal_events: Sequence[str] = (),
) -> Probe:
    """The probe of ``candidates`` ``(1, M, H, 3)`` from the agent's last planning context (the
    state ``env`` is in), scored with ``weights`` and ``terminal_events`` (Eq. 6)."""
    learned = PredictiveController(
        agent.controller.predictor, weights, terminal_events=terminal_events
    )
    predicted = learned.plan(agent.last_context, candidates)
    oracle = PredictiveController(OraclePredictor(), weights, terminal_events=terminal_events)
    simulated = oracle.plan(env, candidates)
    events = simulated.prediction.events[0][..., COLLISION_COLUMNS]
    return Probe(
        predicted.cost,
        simulated.cost,
        (events > 0.5).any(-1).any(-1).numpy(),
        predicted.prediction.displacement[0, :, -1].numpy(),
        simulated.prediction.displacement[0, :, -1].numpy(),
    )


def cat_costs(costs: list[CostBreakdown], dim: int = 0) -> CostBreakdown:
    """Costs joined along ``dim``: 0 stacks states, 1 joins the candidates of one state
    (``total`` and ``terms`` only)."""
    return CostBreakdown(
        total=torch.cat([c.total for c in costs], dim),
        terms={name: torch.cat([c.terms[name] for c in costs], dim) for name in costs[0].terms},
        per_step={},
    )


def _combined(probes: Iterable[Probe], cost_dim: int, combine) -> Probe:
    """``probes`` as one: their costs concatenated along ``cost_dim``, their arrays by
    ``combine`` (``np.concatenate`` or ``np.stack``)."""
    predicted, true, *arrays = zip(*probes, strict=True)
    return Probe(
        cat_costs(list(predicted), cost_dim),
        cat_costs(list(true), cost_dim),
        *(combine(field) for field in arrays),
    )


def joined(*probes: Probe) -> Probe:
    """One state's probes of several sources as one probe of all their candidates, in order."""
    return _combined(probes, 1, np.concatenate)


def stacked(probes: list[Probe]) -> Probe:
    """The probes of single states as one probe of them all."""
    return _combined(probes, 0, np.stack)


def probe_run(
    agent: PlanningAgent,
    random_source: Proposals,
    envs: Iterable,
    seeds: Iterable[int],
    weights: Mapping[str, float],
    every: int = 2,
    max_steps: int = 80,
    progress: bool = True,
    terminal_events: Sequence[str] = (),
    other_source: Proposals | None = None,
) -> dict[str, dict[str, float]]:
    """Drive ``agent`` from each route seed of each env for at most ``max_steps`` steps
    (stopping where the episode ends) and probe every ``every``-th state; the metrics per source,
    pooled over the envs' states (``OTHER`` too with an ``other_source``)."""
    if every < 1 or max_steps < 1:
        raise ValueError("every and max_steps must be >= 1")
    if agent.replan_every != 1:
        raise ValueError("the probed agent must plan at every step (replan_every=1)")
    others = (OTHER,) if other_source is not None else ()
    found: dict[str, list] = {s: [] for s in SOURCES + others}
    routes = [(env, seed) for env in envs for seed in seeds]
    bar = tqdm(total=len(routes) * max_steps, desc="selection", unit="step", disable=not progress)
    for env, seed in routes:
        obs, info = env.reset(seed=seed)
        agent.reset(env)
        for step in range(max_steps):
            action = agent.act(obs, info)
            if step % every == 0:
                sources = {"proposals": agent.last_plan.candidates, "random": random_source(obs)}
                if other_source is not None:
                    sources[OTHER] = other_source(obs)
                for name, candidates in sources.items():
                    probe = probe_state(agent, env, candidates, weights, terminal_events)
                    found[name].append(probe)
                found["both"].append(joined(found["proposals"][-1], found["random"][-1]))
            obs, _, terminated, truncated, info = env.step(action)
            bar.update()
            if terminated or truncated:
                bar.update(max_steps - step - 1)
                break
    bar.close()
    if not found["proposals"]:
        raise ValueError("no state was probed")
    return {name: source_scores(stacked(rows)) for name, rows in found.items()}


def over_runs(
    results: list[dict[str, dict[str, float]]],
) -> dict[str, dict[str, list[float | None]]]:
    """``[mean, low, high]`` (95 % t-interval, clipped to [0, 1] for the shares and AUROCs, to
    [-1, 1] for the correlations) of every metric over the runs (``None`` where undefined: one
    run has no interval)."""

    def interval(values: list[float], metric: str) -> list[float | None]:
        bounds = (0.0, np.inf) if metric in UNBOUNDED else (0.0, 1.0)
        bounds = (-1.0, 1.0) if metric in CORRELATIONS else bounds
        return [None if np.isnan(v) else v for v in mean_ci(np.array(values), bounds=bounds)]

    return {
        source: {
            metric: interval([r[source][metric] for r in results], metric)
            for metric in results[0][source]
        }
        for source in results[0]
    }


def json_ready(metrics: dict | None) -> dict | None:
    """Nested dicts of metrics with NaN as ``None`` (JSON has no NaN)."""
    if metrics is None:
        return None
    return {
        k: json_ready(v) if isinstance(v, dict) else (None if np.isnan(v) else v)
        for k, v in metrics.items()
    }


def emit_json(data: dict, out: Path | None) -> None:
    """Print ``data`` as JSON, and write it to ``out`` too if given."""
    text = json.dumps(data, indent=2)
    print(text)
    if out:
        out.write_text(text + "\n")


def event_weights(items: Iterable[str]) -> dict[str, float]:
    """``NAME=VALUE`` items -> ``{event: weight}``; an unknown event or a value that is not a
    number is a ``ValueError``."""
    weights = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in EVENT_TYPES:
            raise ValueError(f"--weight: unknown event {name!r}; events are {list(EVENT_TYPES)}")
        try:
            weights[name] = float(value)
        except ValueError:
            raise ValueError(f"--weight takes NAME=VALUE with a number, got {item!r}") from None
    return weights


def add_terminal_events_option(parser: argparse.ArgumentParser) -> None:
    """``--terminal-events``: the events that end a route in the scoring cost."""
    parser.add_argument(
        "--terminal-events",
        nargs="*",
        choices=EVENT_TYPES,
        metavar="EVENT",
        help="events that end a route in the scoring cost (planning.cost.risk_aware_cost; "
        "default: the agent's planner.terminal_events; with no name, none)",
    )


def scoring_terminal_events(override: Sequence[str] | None, planner: Mapping) -> tuple[str, ...]:
    """``override`` (``--terminal-events``) if given, else the planner's ``terminal_events``
    (``planner`` as ``planning.settings.planner_settings`` completes it)."""
    if override is not None:
        return tuple(override)
    return tuple(planner["terminal_events"])


RUN_FILES = ("config.yaml", "world_model.ckpt", "proposer.ckpt")
"""What a finished run must hold for its RaWMPC agent to be probed."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m rawmpc_lit.eval.selection", description=__doc__
    )
    parser.add_argument("--run", type=Path, nargs="+", required=True, help="finished run dirs")
    parser.add_argument(
        "--scenario",
        nargs="+",
        help="scenarios (conf/env/ names) whose routes are driven (default: the run's own)",
    )
    parser.add_argument("--routes", type=int, default=5, help="held-out routes per scenario")
    parser.add_argument("--every", type=int, default=2, help="probe every this many steps")
    parser.add_argument("--max-steps", type=int, default=80, help="steps per route at most")
    parser.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"an event's weight in the scoring cost (events: {', '.join(EVENT_TYPES)})",
    )
    add_terminal_events_option(parser)
    parser.add_argument(
        "--proposer-of",
        type=Path,
        nargs="+",
        metavar="DIR",
        help=f"finished runs, one per --run: the {OTHER} source is the i-th's proposer's "
        "proposals in the i-th run's states (ours)",
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    try:
        overrides = event_weights(args.weight)
    except ValueError as error:
        parser.error(str(error))
    if args.proposer_of and len(args.proposer_of) != len(args.run):
        parser.error(
            f"--proposer-of takes one run per --run: {len(args.proposer_of)} for {len(args.run)}"
        )
    for run in args.run + (args.proposer_of or []):
        if gone := missing_files(run, RUN_FILES):
            parser.error(f"{run} is not a finished RaWMPC run: it lacks {', '.join(gone)}")
    torch.set_num_threads(1)
    per_run = {}
    for run, other in zip(args.run, args.proposer_of or [None] * len(args.run), strict=True):
        cfg = OmegaConf.load(run / "config.yaml")
        planner = planner_settings(cfg.planner)
        try:
            nodes = (
                [scenario_config(cfg, name) for name in args.scenario]
                if args.scenario
                else [OmegaConf.to_container(cfg.env, resolve=True)]
            )
        except ValueError as error:
            parser.error(str(error))
        seeds = range(cfg.eval.first_seed, cfg.eval.first_seed + args.routes)
        agent = rawmpc_agent(run, seed=cfg.seed, random_candidates=0)  # the proposals alone
        per_run[str(run)] = probe_run(
            agent,
            random_proposals(planner["num_candidates"], planner["horizon"], cfg.seed),
            [make_env_from_cfg(node) for node in nodes],
            seeds,
            {**planner["event_weights"], **overrides},
            args.every,
            args.max_steps,
            terminal_events=scoring_terminal_events(args.terminal_events, planner),
            other_source=(
                None
                if other is None
                else proposal_source(other, agent.world_model, planner, cfg.seed)
            ),
        )
    emit_json(
        {"runs": json_ready(per_run), "over_runs": over_runs(list(per_run.values()))}, args.out
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
