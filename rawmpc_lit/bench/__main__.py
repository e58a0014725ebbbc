"""``python -m rawmpc_lit.bench {buffer,env,expert,plan} [--json]``: a table, and a JSON line."""

from __future__ import annotations

import argparse
import json
import sys

from tabulate import tabulate

from rawmpc_lit.bench import buffer as buffer_bench
from rawmpc_lit.bench import env as env_bench
from rawmpc_lit.bench import expert as expert_bench
from rawmpc_lit.bench import plan as plan_bench

BENCHMARKS = {"buffer": buffer_bench, "env": env_bench, "expert": expert_bench, "plan": plan_bench}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.bench", description=__doc__)
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark to run")
    parser.add_argument("--json", action="store_true", help="end with one JSON object on a line")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    args = parser.parse_args(argv)
    module = BENCHMARKS[args.name]
    results = module.run(quick=args.quick)
    rows = [
        (key, f"{value:.4g}" if isinstance(value, float) else value, module.UNITS.get(key, ""))
        for key, value in results.items()
    ]
    print(tabulate(rows, headers=["metric", "value", "unit / target"], tablefmt="github"))
    if args.json:
        print(json.dumps(results, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
