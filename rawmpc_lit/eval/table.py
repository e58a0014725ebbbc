"""Benchmark tables from the results store: mean and 95% interval per evaluated run.

``python -m rawmpc_lit.eval.table [--results PATH] [--agents a b ...] [--scenarios s ...]
[--columns c ...] [--route-seeds FIRST STOP]`` prints the Markdown table of DS / SR / Efficiency
/ Comfortness (and RC, PDMS in percent; or the ``--columns`` of ``COLUMNS`` and ``RATES``, e.g.
``Collision``) of every run in the store, over all its scenarios or the ``--scenarios`` given
(and only the route seeds in ``[FIRST, STOP)`` with ``--route-seeds``: a 60-route run's first
30 are ``10000 10030``). An agent evaluated under two configs (say, before and after a change to
its training) has a row for each; the ``config`` column (the start of the config hash) tells
them apart, and the ``run`` column names the run (a sweep's is ``<ablation>/<row>/seed<s>``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from rawmpc_lit.eval import events
from rawmpc_lit.eval.metrics import mean_ci, poisson_rate, wilson
from rawmpc_lit.eval.store import ResultStore

PERCENT = (0.0, 100.0)
COLUMNS: dict[str, tuple[str, float, tuple[float, float]]] = {
    "DS": ("driving_score", 1.0, PERCENT),
    "SR": ("success", 100.0, PERCENT),
    "Efficiency": ("efficiency", 1.0, (0.0, np.inf)),
    "Comfortness": ("comfortness", 1.0, PERCENT),
    "RC": ("route_completion", 1.0, PERCENT),
    "Collision": ("collision", 100.0, PERCENT),
    "StaticCollision": ("infractions/collision_static", 100.0, PERCENT),
    "VehicleCollision": ("infractions/collision_vehicle", 100.0, PERCENT),
    "OffRoad": ("ended_off_road", 100.0, PERCENT),
    "Stuck": ("ended_stuck", 100.0, PERCENT),
    "PDMS": ("pdms", 100.0, PERCENT),
    "NC": ("nc", 100.0, PERCENT),
    "DAC": ("dac", 100.0, PERCENT),
    "EP": ("ep", 100.0, PERCENT),
    "TTC": ("ttc", 100.0, PERCENT),
    "C": ("c", 100.0, PERCENT),
}
"""Table columns that are a mean over items (routes, PDMS states): the store's metric, the
scale it is shown at (PDMS and its sub-scores in percent, as the paper prints them) and the
bounds its interval is clipped to. ``Collision`` is the share of routes with any collision,
``StaticCollision`` and ``VehicleCollision`` the shares whose collision was with an obstacle or a
vehicle standing still, and with a moving vehicle (a route ends at its first collision, so the
two add up to ``Collision``), ``OffRoad`` and ``Stuck`` the shares that ended off the road and
stuck (stopped too long)."""

RATES: dict[str, tuple[str, str, float]] = {
    "CollisionPerKm": ("collision", "progress_m", 1000.0),
}
"""Columns that are a rate per exposure over a run's routes: the store's count metric, its
exposure metric and the scale. ``CollisionPerKm`` counts the routes with a collision per km of
route driven (the routes' progress summed): where ``Collision`` falls when routes end early, off
the road or stuck, this does not. Garwood's exact Poisson interval."""

SHARES = ("SR", "Collision", "StaticCollision", "VehicleCollision", "OffRoad", "Stuck")
"""Columns that are a share of routes (0/1 per route)."""

LOWER_IS_BETTER = frozenset(
    {"Collision", "StaticCollision", "VehicleCollision", "OffRoad", "Stuck", "CollisionPerKm"}
)
"""Columns where a smaller value is the better one (every other column: larger)."""

CONFIG_DIGITS = 8
"""Characters of the config hash the table shows."""


def column_values(run: pd.DataFrame, column: str) -> np.ndarray:
    """One run's finite per-item values of a ``COLUMNS`` column, scaled."""
    metric, scale, _ = COLUMNS[column]
    values = run.loc[run.metric == metric, "value"].to_numpy(dtype=float) * scale
    return values[np.isfinite(values)]


_kept_pivots: dict[int, tuple[pd.DataFrame, pd.DataFrame]] | None = None
"""Inside ``pivots_kept``: each run frame's ``by_item``, by the frame's id."""


@contextmanager
def pivots_kept() -> Iterator[None]:
    """Inside the block ``by_item`` pivots each run frame once and gives that table again (the
    comparisons read every run's table once per statistic and column). The frames, and the tables
    it gives, must not be changed in place inside it."""
    global _kept_pivots
    outer = _kept_pivots
    _kept_pivots = {} if outer is None else outer
    try:
        yield
    finally:
        _kept_pivots = outer


def by_item(run: pd.DataFrame) -> pd.DataFrame:
    """One run's results as a table of items (scenario, route seed) by metric."""
    if _kept_pivots is None:
        return _pivot(run)
    kept = _kept_pivots.get(id(run))
    if kept is None or kept[0] is not run:  # a new frame, or one with a freed frame's id
        kept = _kept_pivots[id(run)] = (run, _pivot(run))
    return kept[1]


def _pivot(run: pd.DataFrame) -> pd.DataFrame:
    return run.pivot_table(index=["scenario", "route_seed"], columns="metric", values="value")


def rate(wide: pd.DataFrame, column: str) -> tuple[float, float, float]:
    """A ``RATES`` column of one run's ``by_item``: the rate and its interval (nan without the
    metrics)."""
    count_metric, exposure_metric, scale = RATES[column]
    if count_metric not in wide or exposure_metric not in wide:
        return math.nan, math.nan, math.nan
    both = wide[[count_metric, exposure_metric]].dropna()
    value, low, high = poisson_rate(both[count_metric].sum(), both[exposure_metric].sum())
    return value * scale, low * scale, high * scale


def interval(values: np.ndarray, column: str) -> dict[str, float]:
    """Mean and 95% Student-t interval (clipped to the column's bounds) and n."""
    mean, low, high = mean_ci(values, bounds=COLUMNS[column][2])
    return {"mean": mean, "low": low, "high": high, "n": len(values)}


def summarize(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (run, config hash): each metric's mean, 95% interval and n."""
    rows = []
    for (run_id, agent, key), run in frame.groupby(["run_id", "agent", "config_hash"]):
        wide = by_item(run)
        row: dict[str, object] = {"run_id": run_id, "agent": agent, "config_hash": key}
        for column in COLUMNS:
            values = column_values(run, column)
            if len(values):
                for stat, value in interval(values, column).items():
                    row[f"{column}/{stat}"] = value
        for column in RATES:
            value, low, high = rate(wide, column)
            if np.isfinite(value):
                row.update({f"{column}/mean": value, f"{column}/low": low, f"{column}/high": high})
        for column in SHARES:  # a share of routes: Wilson's interval rather than Student's
            metric = COLUMNS[column][0]
            if metric in wide:
                hits = wide[metric].dropna().to_numpy()
                low, high = wilson(int(hits.sum()), len(hits))
                row.update({f"{column}/low": 100 * low, f"{column}/high": 100 * high})
        if "kept" in wide:
            kept = wide[wide["kept"] > 0].sum()
            row.update({f"events/{k}": v for k, v in events.scores(kept.to_dict()).items()})
            row["events/episodes"] = int((wide["kept"] > 0).sum())
        rows.append(row)
    return pd.DataFrame(rows)


def interval_text(mean: float, low: float, high: float, digits: int = 1) -> str:
    """``mean [low, high]``; the mean alone without an interval, ``–`` without a mean."""
    if not np.isfinite(mean):
        return "–"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def cell(row: pd.Series, column: str, digits: int = 1) -> str:
    stats = (row.get(f"{column}/{stat}", math.nan) for stat in ("mean", "low", "high"))
    return interval_text(*stats, digits)


def add_columns_option(parser: argparse.ArgumentParser, default: tuple[str, ...]) -> None:
    """``--columns C ...``: any of ``COLUMNS`` and ``RATES``."""
    parser.add_argument(
        "--columns", nargs="+", choices=[*COLUMNS, *RATES], default=list(default), metavar="C"
    )


def add_route_seeds_option(parser: argparse.ArgumentParser) -> None:
    """``--route-seeds FIRST STOP``: only the tasks (routes, PDMS states, event episodes) whose
    route seed lies in ``[FIRST, STOP)``; read it with ``route_seeds``."""
    parser.add_argument(
        "--route-seeds",
        nargs=2,
        type=int,
        metavar=("FIRST", "STOP"),
        help="only the tasks whose route seed lies in [FIRST, STOP) (default: all)",
    )


def route_seeds(parser: argparse.ArgumentParser, args: argparse.Namespace) -> range | None:
    """The ``--route-seeds`` as a range (``None`` where not given); an empty one is an error."""
    if args.route_seeds is None:
        return None
    seeds = range(*args.route_seeds)
    if not seeds:
        parser.error(f"--route-seeds {args.route_seeds[0]} {args.route_seeds[1]} holds no seed")
    return seeds


def within(frame: pd.DataFrame, seeds: range | None) -> pd.DataFrame:
    """The rows of ``frame`` whose route seed lies in ``seeds`` (all of them for ``None``)."""
    if seeds is None:
        return frame
    return frame[frame.route_seed.between(seeds.start, seeds.stop - 1)]


DEFAULT_COLUMNS = ("DS", "SR", "Efficiency", "Comfortness", "RC", "PDMS")


def markdown(summary: pd.DataFrame, columns: tuple[str, ...] = DEFAULT_COLUMNS) -> str:
    """The benchmark table: mean [95% interval] per metric; routes = n of DS (PDMS: states)."""
    table = pd.DataFrame(
        {
            "agent": summary["agent"],
            "config": summary["config_hash"].str[:CONFIG_DIGITS],
            "run": summary["run_id"],
            "routes": summary.get("DS/n", pd.Series(dtype=float)).fillna(0).astype(int),
            **{c: [cell(r, c) for _, r in summary.iterrows()] for c in columns},
        }
    )
    return table.to_markdown(index=False)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.table", description=__doc__)
    parser.add_argument("--results", type=Path, default=Path("outputs/results.sqlite"))
    parser.add_argument("--agents", nargs="*", help="only these agents (default: all)")
    parser.add_argument("--scenarios", nargs="*", help="only these scenarios (default: all)")
    add_columns_option(parser, DEFAULT_COLUMNS)
    add_route_seeds_option(parser)
    args = parser.parse_args(argv)
    seeds = route_seeds(parser, args)
    if not args.results.is_file():
        parser.error(f"no results store at {args.results}; run python -m rawmpc_lit.evaluate first")
    where = {"agent": args.agents, "scenario": args.scenarios}
    frame = ResultStore(args.results).frame(**{k: v for k, v in where.items() if v})
    frame = within(frame[frame.run_id != "pdms_reference"], seeds)
    if frame.empty:
        parser.error("no results match the filters")
    print(markdown(summarize(frame), tuple(args.columns)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
