"""Two sweep rows side by side, paired by seed, from any two results stores.

``python -m rawmpc_lit.compare --a STORE RUN --b STORE RUN [--columns C ...]`` prints, for each
column, each row's mean over its seeds [95% t-interval], ``a - b`` paired over their common
seeds [95% interval], the same with the seeds' variance floored at what the routes' sampling
gives a seed (``report.floored_difference``: rare events on a few seeds can agree to a
zero-width interval) and the share of that difference's spread the routes' sampling explains
(``report.route_share``); for a share of routes (``Collision``, ``SR``, ...) also the routes
where only ``a`` or only ``b`` had it, over all the common seeds, with their exact sign test.
A ``RUN`` is ``<ablation>/<row>`` as the sweep names its runs
(``quality/rawmpc``). This is the report's comparison for rows the ablation's claims do not
pair: rows of two sweep directories (the same row under two command lines, say) or two rows of
one store. ``--route-seeds FIRST STOP`` keeps only the tasks whose route seed lies in
``[FIRST, STOP)``: a 60-route run's first 30 routes, or its routes 30-59 alone;
``--scenarios S [S ...]`` only the tasks of those scenarios.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pandas as pd
from scipy import stats

from rawmpc_lit.eval.store import ResultStore
from rawmpc_lit.eval.table import (
    RATES,
    SHARES,
    add_columns_option,
    add_route_seeds_option,
    by_item,
    interval_text,
    pivots_kept,
    route_seeds,
    within,
)
from rawmpc_lit.report import (
    cell,
    difference,
    floored_difference,
    load_runs,
    replicates,
    route_contributions,
    route_share,
)

DEFAULT_COLUMNS = ("Collision", "CollisionPerKm", "OffRoad", "Stuck", "RC", "DS")


def seed_runs(store: ResultStore, run: str) -> dict[int, pd.DataFrame]:
    """Seed -> results of the sweep row ``run`` (``<ablation>/<row>``) in ``store``; a
    ``ValueError`` names the rows the store holds where it has no such row."""
    ablation, _, row = run.partition("/")
    rows = load_runs(store, ablation)
    if not row or row not in rows:
        held = sorted(f"{a}/{r}" for a, r in runs_in(store))
        raise ValueError(f"{store.path} holds no runs of {run!r}; it holds {held}")
    return rows[row]


def runs_in(store: ResultStore) -> set[tuple[str, str]]:
    """The ``(ablation, row)`` pairs of a store's sweep runs (``<ablation>/<row>/seed<k>``)."""
    names = store.current_frame().run_id.unique()
    return {tuple(name.split("/")[:2]) for name in names if name.count("/") == 2}


def discordant_routes(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str
) -> tuple[int, int, float]:
    """For a share of routes (``SHARES``: 0 or 1 on each route), over every common seed's routes
    paired by (scenario, route seed): how many routes have it under ``a`` only and under ``b``
    only, and the exact two-sided sign test's p of those counts (McNemar's exact test: were the
    rows alike, each such route would be ``a``'s or ``b``'s with probability 1/2). It treats
    all routes as independent, the trainings' spread left out: it tests the routes, not the
    seeds. Where both rows' seeds are ``replicates`` of one run, that run's routes count once.
    (0, 0, nan) without such routes."""
    seeds = sorted(set(a) & set(b))
    if replicates(a) and replicates(b):
        seeds = seeds[:1]
    only_a = only_b = 0
    for seed in seeds:
        paired = route_contributions(by_item(a[seed]), by_item(b[seed]), column)
        if paired is not None:
            only_a, only_b = only_a + int((paired > 0).sum()), only_b + int((paired < 0).sum())
    if only_a + only_b == 0:
        return 0, 0, math.nan
    return only_a, only_b, float(stats.binomtest(only_a, only_a + only_b).pvalue)


def discordant_text(a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], column: str) -> str:
    """``discordant_routes`` as the table prints it: ``a only / b only (p)``."""
    if column not in SHARES:
        return "–"
    only_a, only_b, p = discordant_routes(a, b, column)
    return f"{only_a} / {only_b}" + (f" (p {p:.2g})" if math.isfinite(p) else "")


def comparison(
    a: dict[int, pd.DataFrame], b: dict[int, pd.DataFrame], columns: tuple[str, ...]
) -> pd.DataFrame:
    """One line per column: each row's cell over its seeds, ``a - b`` paired by seed and the
    routes' share of that difference's spread; ``ValueError`` with fewer than two common seeds."""
    common = sorted(set(a) & set(b))
    if len(common) < 2:
        raise ValueError(
            f"pairing by seed needs two common seeds or more; a has {sorted(a)}, b {sorted(b)}"
        )
    a, b = {s: a[s] for s in common}, {s: b[s] for s in common}
    lines = []
    for column in columns:
        digits = 2 if column in RATES else 1
        share = route_share(a, b, column)
        cells = [cell(runs, column) for runs in (a, b)]
        lines.append(
            {
                "column": column,
                **{
                    side: interval_text(c.mean, c.low, c.high, digits)
                    for side, c in zip(("a", "b"), cells, strict=True)
                },
                "a - b, paired": interval_text(*difference(a, b, column), digits),
                "routes' floor": interval_text(*floored_difference(a, b, column), digits),
                "routes' share": f"{min(share, 1.0):.0%}" if math.isfinite(share) else "–",
                "a only / b only": discordant_text(a, b, column),
                "seeds": len(common),
            }
        )
    return pd.DataFrame(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.compare", description=__doc__)
    for side in ("a", "b"):
        parser.add_argument(f"--{side}", nargs=2, required=True, metavar=("STORE", "RUN"))
    add_columns_option(parser, DEFAULT_COLUMNS)
    add_route_seeds_option(parser)
    parser.add_argument(
        "--scenarios", nargs="+", metavar="S", help="only these scenarios (default: all)"
    )
    args = parser.parse_args(argv)
    seeds = route_seeds(parser, args)
    sides = []
    for store_path, run in (args.a, args.b):
        if not Path(store_path).is_file():
            parser.error(f"no results store at {store_path}")
        try:
            runs = seed_runs(ResultStore(store_path), run)
        except ValueError as error:
            parser.error(str(error))
        if args.scenarios:
            held = set().union(*(set(frame.scenario) for frame in runs.values()))
            if unknown := sorted(set(args.scenarios) - held):
                parser.error(f"{run} has no routes of {unknown}; it has {sorted(held)}")
            runs = {s: frame[frame.scenario.isin(args.scenarios)] for s, frame in runs.items()}
        kept = {seed: within(frame, seeds) for seed, frame in runs.items()}
        sides.append({seed: frame for seed, frame in kept.items() if len(frame)})
    try:
        with pivots_kept():
            table = comparison(*sides, tuple(args.columns))
    except ValueError as error:
        parser.error(str(error))
    print(f"a: {args.a[1]} ({args.a[0]})\nb: {args.b[1]} ({args.b[0]})")
    if seeds is not None:
        print(f"route seeds: {seeds.start} to {seeds.stop - 1}")
    if args.scenarios:
        print(f"scenarios: {', '.join(args.scenarios)}")
    print()
    print(table.to_markdown(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
