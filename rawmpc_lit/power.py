"""How often a paired comparison of two rows' collision shares finds a gap, by simulation.

``python -m rawmpc_lit.power --rates PA PB [--seeds 4 6 8] [--routes 120 240 480] [--draws N]``
prints, for each number of seeds and of routes per seed, the share of ``N`` simulated sweeps
whose ``a - b`` interval lies below 0: the interval that ``report.floored_difference`` gives
(paired by seed, the seeds' variance at least the routes' sampling variance of a seed). Each
route collides independently, at ``PA`` in row a and ``PB`` in row b, as when the routes explain
all of the seeds' spread (``report.route_share`` near 1). This is how many seeds and routes a
plan needs before a gap of that size can show.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy import stats


def floored_upper_bounds(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The upper end of ``report.floored_difference``'s 95% interval of ``a - b`` (in the share's
    units, not points) for each draw: ``a`` and ``b`` are ``(draws, seeds, routes)`` 0/1
    outcomes, paired by route."""
    seeds, routes = a.shape[1:]
    d = a.astype(float) - b
    per_seed = d.mean(axis=2)
    sampling = (d.var(axis=2, ddof=1) / routes).mean(axis=1)
    variance = np.maximum(per_seed.var(axis=1, ddof=1), sampling)
    return per_seed.mean(axis=1) + stats.t.ppf(0.975, seeds - 1) * np.sqrt(variance / seeds)


def power(pa: float, pb: float, seeds: int, routes: int, draws: int, seed: int = 0) -> float:
    """The share of ``draws`` simulated sweeps whose floored interval of ``a - b`` lies below 0."""
    rng = np.random.default_rng(seed)
    a = rng.random((draws, seeds, routes)) < pa
    b = rng.random((draws, seeds, routes)) < pb
    return float(np.mean(floored_upper_bounds(a, b) < 0))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.power", description=__doc__)
    parser.add_argument("--rates", nargs=2, type=float, required=True, metavar=("PA", "PB"))
    parser.add_argument("--seeds", nargs="+", type=int, default=[4, 6, 8])
    parser.add_argument("--routes", nargs="+", type=int, default=[120, 240, 480])
    parser.add_argument("--draws", type=int, default=4000)
    args = parser.parse_args(argv)
    if not all(0.0 <= p <= 1.0 for p in args.rates):
        parser.error(f"--rates {args.rates[0]} {args.rates[1]}: each a share of routes in [0, 1]")
    if min(args.seeds) < 2 or min(args.routes) < 2 or args.draws < 1:
        parser.error("two seeds and two routes per seed at least, and one draw")
    print("| seeds | routes per seed | power |\n|---|---|---|")
    for seeds in args.seeds:
        for routes in args.routes:
            print(f"| {seeds} | {routes} | {power(*args.rates, seeds, routes, args.draws):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
