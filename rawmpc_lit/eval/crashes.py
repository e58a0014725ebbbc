"""``python -m rawmpc_lit.eval.crashes --eval DIR [DIR ...]``: could the agent have escaped the
collisions it had in the benchmark?

The benchmark's own collisions, probed. ``DIR`` is an evaluated run's ``eval`` directory: the
``config.yaml`` the benchmark ran with and its saved ``trajectories/``. Each route there that
ended in a collision is driven again exactly as the benchmark drove it: the same agent seeded by
the task (``runner.build_agent``) in the same scenario env (``runner.scenario_env``), every
action checked against the saved trajectory's, so that a replay that departs from it is an
error, not a silent other route. The state ``s`` policy steps before the colliding one (``s = 1``:
the last decision before the collision; ``--before``) is probed as ``selection`` probes a state:
the agent's own candidates (``proposals``: for RaWMPC the proposer's ``N``, with the ``K``
random ones of ``planner.random_candidates`` if set; for the random-candidate agent its random
ones) and ``N`` random smooth candidates (``random``), each scored by the world model (Eq. 6)
and rolled out in a copy of the simulator. Per offset and source, ``selection``'s metrics:
``any_collision_free`` says whether the collision could still be avoided with such candidates
from there (by a candidate that does not collide within ``H``, whether or not it keeps to the
road), ``missed_escape`` how often the world model's cost then picks one that collides. What the
agent itself executed is ``argmin_collides`` for ``proposals`` when it selects
(``planner.action_selection``), ``first_collides`` when it does not (the proposer alone).

Over several runs (training seeds) the metrics are given per run, pooled over all their states,
and as the mean and 95 % t-interval over the runs that had a collision. ``kinds`` counts, per run
and pooled, what each collision hit (``collision_kind``): something static, or a vehicle in
front of the ego, behind it or beside it. ``manoeuvres`` counts, per kind of a moving partner,
what that vehicle did in the ``--window`` policy steps before the colliding one (``manoeuvre``:
changed lane, braked by ``--braking`` m/s² or more, or neither), and ``ego_manoeuvres`` the same
of the ego, per kind.
"""

from __future__ import annotations

import argparse
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from highway_env.road.road import Road
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from rawmpc_lit.agents.rawmpc import PlanningAgent, Proposals, random_proposals
from rawmpc_lit.eval import runner
from rawmpc_lit.eval.selection import (
    SOURCES,
    Probe,
    add_terminal_events_option,
    emit_json,
    joined,
    json_ready,
    over_runs,
    probe_state,
    scoring_terminal_events,
    source_scores,
    stacked,
)
from rawmpc_lit.paths import missing_files
from rawmpc_lit.planning.settings import planner_settings

COLLISION = "collision"
"""A route's ``termination`` when it ended at a collision."""
KINDS = ("static", "front", "rear", "side")
"""What a collision hit (``collision_kind``)."""
MANOEUVRES = ("lane_change", "braking", "steady")
"""What a vehicle did before a collision (``manoeuvre``)."""

VehicleState = tuple[float, Hashable, Hashable]
"""A vehicle's ``(speed [m/s], lane index, target lane index)`` at the start of a policy step."""
TrafficSnapshot = dict[int, VehicleState]
"""Every vehicle on the road (by ``id``) at the start of a policy step (``traffic_snapshot``)."""


@dataclass
class Replay:
    """A collided route replayed (``probe_before_collision``): ``{s: {source: probe}}`` and the
    traffic at the start of every policy step, the colliding one last."""

    probes: dict[int, dict[str, Probe]]
    traffic: list[TrafficSnapshot]


@dataclass(frozen=True)
class Collision:
    """What a collision hit (``kind``, of ``KINDS``) and what the moving partner (``None`` if
    static) and the ego did before it (``manoeuvre``)."""

    kind: str
    partner: str | None
    ego: str


CollidedRoute = tuple[str, int, np.ndarray]
"""``(scenario, route seed, actions (T, 3))`` of a saved route that ended in a collision."""


def collided_routes(eval_dir: Path, scenarios: Iterable[str] | None = None) -> list[CollidedRoute]:
    """Each saved route of ``eval_dir`` that ended in a collision (of ``scenarios`` only, if
    given), in file order; the part files a killed save leaves are skipped."""
    files = [
        path
        for path in sorted((eval_dir / "trajectories").glob("*.npz"))
        if not path.name.endswith(".partial.npz")
    ]
    if not files:
        raise FileNotFoundError(f"{eval_dir / 'trajectories'} holds no saved route")
    wanted = None if scenarios is None else set(scenarios)
    found = []
    for path in files:
        scenario, _, seed = path.stem.rpartition("_")
        if wanted is not None and scenario not in wanted:
            continue
        with np.load(path) as saved:
            if str(saved["termination"]) == COLLISION:
                found.append((scenario, int(seed), saved["actions"]))
    return found


def probe_before_collision(
    agent: PlanningAgent,
    env: gym.Env,
    route_seed: int,
    actions: np.ndarray,
    offsets: Sequence[int],
    random_source: Proposals,
    weights: Mapping[str, float],
    terminal_events: Sequence[str] = (),
) -> Replay:
    """Drive ``agent`` in ``env`` (the scenario the route was driven in) on the route of
    ``route_seed`` along its saved ``actions`` ``(T, 3)``, which ended in a collision, and probe
    the state ``s`` steps before the colliding step for each ``s`` of ``offsets`` (``1 <= s <=
    T``; larger ones are skipped), scored with ``weights`` and ``terminal_events``; the traffic
    is recorded at every step. A replay whose actions or ending differ from the saved ones is a
    ``ValueError``."""
    if not isinstance(agent, PlanningAgent):
        raise TypeError(f"only a planning agent's candidates can be probed, not {type(agent)}")
    if agent.replan_every != 1:
        raise ValueError("the probed agent must plan at every step (replan_every=1)")
    if min(offsets, default=1) < 1:
        raise ValueError(f"offsets are policy steps before the collision, >= 1: got {offsets}")
    steps = len(actions)
    at_step = {steps - s: s for s in offsets if s <= steps}
    probes: dict[int, dict[str, Probe]] = {}
    traffic = []
    obs, info = env.reset(seed=route_seed)
    agent.reset(env.unwrapped)
    for step, saved in enumerate(actions):
        traffic.append(traffic_snapshot(env.unwrapped.road))
        action = np.asarray(agent.act(obs, info), dtype=np.float32)
        if not np.allclose(action, saved, atol=1e-5):
            raise ValueError(
                f"route {route_seed}: the replay departs from the saved trajectory at step {step} "
                f"({action.tolist()} against {saved.tolist()}): not the agent it was driven with"
            )
        if step in at_step:
            own = probe_state(agent, env, agent.last_plan.candidates, weights, terminal_events)
            other = probe_state(agent, env, random_source(obs), weights, terminal_events)
            probes[at_step[step]] = {"proposals": own, "random": other, "both": joined(own, other)}
        obs, _, terminated, truncated, info = env.step(action)
        if (terminated or truncated) and step < steps - 1:
            raise ValueError(f"route {route_seed}: the replay ended at step {step} of {steps}")
    if info["termination"] != COLLISION:
        raise ValueError(
            f"route {route_seed}: the replay ended in {info['termination']!r}, not a collision"
        )
    return Replay(probes, traffic)


def traffic_snapshot(road: Road) -> TrafficSnapshot:
    """Each vehicle of ``road``'s speed, lane and target lane (its own lane if it steers to no
    other), keyed by the vehicle's ``id``."""
    return {
        id(vehicle): (
            float(vehicle.speed),
            vehicle.lane_index,
            getattr(vehicle, "target_lane_index", vehicle.lane_index),
        )
        for vehicle in road.vehicles
    }


def manoeuvre(history: Sequence[VehicleState], seconds: float, deceleration: float) -> str:
    """What a vehicle did over ``history``, its states ``seconds`` apart from first to last
    (oldest first): ``"lane_change"`` if its lane changed or it was steering to another lane,
    else ``"braking"`` if its speed fell by ``deceleration`` [m/s²] x ``seconds`` or more, else
    ``"steady"``."""
    if len(history) < 2 or seconds <= 0:
        raise ValueError("a manoeuvre needs two or more states, some time apart")
    lanes = {lane for _, lane, _ in history}
    if len(lanes) > 1 or any(target != lane for _, lane, target in history):
        return "lane_change"
    if history[0][0] - history[-1][0] >= deceleration * seconds:
        return "braking"
    return "steady"


def vehicle_history(traffic: Sequence[TrafficSnapshot], vehicle: object) -> list[VehicleState]:
    """``vehicle``'s states in the snapshots of ``traffic`` that hold it, in order."""
    key = id(vehicle)
    return [snapshot[key] for snapshot in traffic if key in snapshot]


def relative_kind(offset: np.ndarray, heading: float, overlap: float) -> str:
    """Where a vehicle lies around the ego, from ``offset``, its position minus the ego's (world
    frame, [m]), and the ego's ``heading`` [rad]: ``"front"`` or ``"rear"`` when the two overlap
    sideways (less than ``overlap`` apart across the ego's heading), ``"side"`` otherwise."""
    along = offset[0] * np.cos(heading) + offset[1] * np.sin(heading)
    across = offset[1] * np.cos(heading) - offset[0] * np.sin(heading)
    if abs(across) >= overlap:
        return "side"
    return "front" if along > 0 else "rear"


def collision_kind(env: gym.Env) -> tuple[str, object]:
    """What the ego of ``env``, which has just collided, hit (its ``event_monitor``'s
    ``collision_partner``), and that partner: ``"static"`` for what the monitor counts as
    ``collision_static`` (an obstacle, a vehicle standing still), else that vehicle's place around
    the ego (``relative_kind``, overlapping sideways within half the two vehicles' widths)."""
    scenario = env.unwrapped
    ego, monitor = scenario.vehicle, scenario.event_monitor
    partner = monitor.collision_partner(scenario.road, ego)
    if not ego.crashed or partner is None:
        raise ValueError("the ego has not collided with anything")
    if monitor.is_static(partner):
        return "static", partner
    overlap = (ego.WIDTH + partner.WIDTH) / 2
    return relative_kind(partner.position - ego.position, ego.heading, overlap), partner


def describe_collision(
    env: gym.Env, traffic: Sequence[TrafficSnapshot], window: int, deceleration: float
) -> Collision:
    """The collision ``env``'s ego has just had (``collision_kind``), with what its moving
    partner and the ego did over the last ``window`` policy steps of ``traffic`` (``Replay``'s)
    before the colliding one ended (``manoeuvre`` at ``deceleration``)."""
    if window < 1:
        raise ValueError(f"the window is policy steps, >= 1: got {window}")
    scenario = env.unwrapped
    kind, partner = collision_kind(env)
    recent = traffic[-window - 1 :]
    step_seconds = 1.0 / scenario.config["policy_frequency"]

    def did(vehicle: object) -> str:
        history = vehicle_history(recent, vehicle)
        if len(history) < 2:
            return "steady"  # on the road too briefly to say
        return manoeuvre(history, step_seconds * (len(history) - 1), deceleration)

    return Collision(kind, None if kind == "static" else did(partner), did(scenario.vehicle))


def probe_evaluation(
    cfg: DictConfig,
    run_dir: Path,
    routes: list[CollidedRoute],
    offsets: Sequence[int],
    progress: bool = True,
    terminal_events: Sequence[str] | None = None,
    window: int = 2,
    deceleration: float = 2.0,
) -> tuple[dict[int, list[dict[str, Probe]]], list[Collision]]:
    """Every collided route of ``routes`` (``collided_routes``) replayed with the agent of the
    evaluation config ``cfg`` (trained run ``run_dir``) and probed: ``{s: [{source: probe}]}``,
    one entry per route collided ``s`` or more steps after its start, and each route's collision
    (``describe_collision`` over ``window`` steps at ``deceleration``), in ``routes``' order. The
    candidates are scored with the agent's cost, or with ``terminal_events`` instead of its own
    if given."""
    planner = planner_settings(cfg.planner)
    found: dict[int, list[dict[str, Probe]]] = {s: [] for s in offsets}
    collisions = []
    for scenario, seed, actions in tqdm(routes, desc="collisions", disable=not progress):
        agent = runner.build_agent(cfg, run_dir, seed)
        env = runner.scenario_env(cfg, scenario, agent.env_config, expert=False)
        source = random_proposals(planner["num_candidates"], planner["horizon"], seed)
        replay = probe_before_collision(
            agent,
            env,
            seed,
            actions,
            offsets,
            source,
            planner["event_weights"],
            scoring_terminal_events(terminal_events, planner),
        )
        for s, probe in replay.probes.items():
            found[s].append(probe)
        collisions.append(describe_collision(env, replay.traffic, window, deceleration))
    return found, collisions


def kind_counts(kinds: Iterable[str]) -> dict[str, int]:
    """How many of ``kinds`` (``collision_kind``'s) are each of ``KINDS``."""
    kinds = list(kinds)
    return {kind: kinds.count(kind) for kind in KINDS}


def manoeuvre_counts(collisions: Iterable[Collision], who: str) -> dict[str, dict[str, int]]:
    """Per kind of ``collisions``, how many times ``who`` (``"partner"`` or ``"ego"``) did each
    of ``MANOEUVRES`` (static collisions have no partner's)."""
    collisions = list(collisions)
    kinds = KINDS[1:] if who == "partner" else KINDS
    return {
        kind: {
            done: sum(c.kind == kind and getattr(c, who) == done for c in collisions)
            for done in MANOEUVRES
        }
        for kind in kinds
    }


def scores(probes: list[dict[str, Probe]]) -> dict[str, dict[str, float]] | None:
    """The metrics per source over the probed states (``None`` without any)."""
    if not probes:
        return None
    return {name: source_scores(stacked([p[name] for p in probes])) for name in SOURCES}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.crashes", description=__doc__)
    parser.add_argument(
        "--eval", type=Path, nargs="+", required=True, help="evaluated runs' eval directories"
    )
    parser.add_argument("--scenario", nargs="+", help="only the routes of these scenarios")
    parser.add_argument(
        "--before",
        type=int,
        nargs="+",
        default=[1, 2, 4, 6],
        help="policy steps before the collision at which to probe (default: 1 2 4 6)",
    )
    parser.add_argument(
        "--window",
        type=int,
        default=2,
        help="policy steps before the colliding one over which a manoeuvre is read (default: 2)",
    )
    parser.add_argument(
        "--braking",
        type=float,
        default=2.0,
        help="the mean deceleration [m/s²] over the window that counts as braking (default: 2)",
    )
    add_terminal_events_option(parser)
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    if min(args.before) < 1:
        parser.error("--before takes policy steps before the collision, each >= 1")
    if args.window < 1:
        parser.error("--window takes policy steps, >= 1")
    for eval_dir in args.eval:
        if missing_files(eval_dir, ["config.yaml"]):
            parser.error(f"{eval_dir} is not an evaluation directory: it has no config.yaml")
    torch.set_num_threads(1)  # as the benchmark's workers plan
    per_run: dict[str, dict[int, list]] = {}
    collisions: dict[str, list[Collision]] = {}
    for eval_dir in args.eval:
        cfg = OmegaConf.load(eval_dir / "config.yaml")
        run_dir = Path(cfg.checkpoint)
        if not run_dir.is_dir():
            parser.error(
                f"{eval_dir} evaluated the run {run_dir}, which is not here (a relative path is "
                "read from the directory the evaluation ran in)"
            )
        routes = collided_routes(eval_dir, args.scenario)
        print(f"{eval_dir}: {len(routes)} routes ended in a collision")
        per_run[str(eval_dir)], collisions[str(eval_dir)] = probe_evaluation(
            cfg,
            run_dir,
            routes,
            args.before,
            terminal_events=args.terminal_events,
            window=args.window,
            deceleration=args.braking,
        )
    out: dict = {"runs": {}, "pooled": {}, "over_runs": {}}
    pooled = [c for run in collisions.values() for c in run]
    out["kinds"] = {run: kind_counts(c.kind for c in hit) for run, hit in collisions.items()}
    out["kinds"]["pooled"] = kind_counts(c.kind for c in pooled)
    for who, name in (("partner", "manoeuvres"), ("ego", "ego_manoeuvres")):
        out[name] = {run: manoeuvre_counts(hit, who) for run, hit in collisions.items()}
        out[name]["pooled"] = manoeuvre_counts(pooled, who)
    for s in args.before:
        runs = {run: scores(found[s]) for run, found in per_run.items()}
        out["runs"][s] = {run: json_ready(m) for run, m in runs.items()}
        out["pooled"][s] = json_ready(scores([p for found in per_run.values() for p in found[s]]))
        kept = [m for m in runs.values() if m is not None]
        out["over_runs"][s] = over_runs(kept) if kept else None
    emit_json(out, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
