"""How far a sweep's evaluations have come, by counting only: no metric's value is read.

``python -m rawmpc_lit.eval.progress STORE [--runs PREFIX ...] [--items N [--rows ROW ...]]``
prints, for every run whose id starts with one of the prefixes (all runs without ``--runs``), how
many items (routes, PDMS states) its current configuration holds (``ResultStore.current_frame``).
With ``--items N`` it also names the seeds of which every row holds ``N`` items, and their run
ids, one per line, for ``python -m rawmpc_lit.eval.store extract --runs``: a plan that reads its
results only once every seed is in can keep what is complete without looking at it. A sweep's
run id is ``<ablation>/<row>/seed<s>``; the row is all before ``/seed``. The rows a complete seed
holds are ``--rows`` (``quality/rawmpc``, say), or else every row counted: name them where a
row's runs may not have begun.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Collection
from pathlib import Path

import pandas as pd

from rawmpc_lit.eval.store import ResultStore

_SEED = re.compile(r"^(?P<row>.+)/seed(?P<seed>\d+)$")


def item_counts(store: ResultStore, prefixes: tuple[str, ...] = ()) -> pd.Series:
    """Distinct (scenario, route seed) items of each run's current configuration, by run id."""
    frame = store.current_frame()
    if prefixes:
        frame = frame[frame.run_id.str.startswith(prefixes)]
    items = frame.drop_duplicates(["run_id", "scenario", "route_seed"])
    return items.groupby("run_id").size().sort_index()


def complete_seeds(
    counts: pd.Series, items: int, rows: Collection[str] = ()
) -> dict[int, list[str]]:
    """The seeds of which every one of ``rows`` (all rows seen in ``counts`` if none are given)
    holds ``items`` items, each with its run ids. A seed that lacks a row, or holds more items
    than asked, is not complete: more items than asked means the plan is not the one the count
    was given for."""
    parsed = {run: _SEED.match(run) for run in counts.index}
    unparsed = [run for run, match in parsed.items() if match is None]
    if unparsed:
        raise ValueError(f"run ids not of the form <row>/seed<s>: {', '.join(unparsed)}")
    rows = set(rows) or {match["row"] for match in parsed.values()}
    by_seed: dict[int, dict[str, str]] = {}
    for run, match in parsed.items():
        by_seed.setdefault(int(match["seed"]), {})[match["row"]] = run
    return {
        seed: sorted(runs[row] for row in rows)
        for seed, runs in sorted(by_seed.items())
        if rows <= set(runs) and all(counts[runs[row]] == items for row in rows)
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.progress")
    parser.add_argument("store", type=Path, help="the results store to count in")
    parser.add_argument("--runs", nargs="+", default=[], metavar="PREFIX", help="run id prefixes")
    parser.add_argument("--items", type=int, help="the items a complete run holds")
    parser.add_argument("--rows", nargs="+", default=[], metavar="ROW", help="a seed's rows")
    args = parser.parse_args(argv)
    if not args.store.is_file():
        parser.error(f"no results store at {args.store}")
    if args.items is not None and args.items < 1:
        parser.error(f"--items must be at least 1, got {args.items}")
    counts = item_counts(ResultStore(args.store), tuple(args.runs))
    if counts.empty:
        parser.error(f"no run of {args.store} matches {' '.join(args.runs) or 'any id'}")
    for run, count in counts.items():
        print(f"{run}\t{count}")
    if args.items is not None:
        try:
            seeds = complete_seeds(counts, args.items, args.rows)
        except ValueError as error:
            parser.error(str(error))
        print(f"seeds with every row at {args.items} items: {' '.join(map(str, seeds)) or 'none'}")
        for runs in seeds.values():
            print("\n".join(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
