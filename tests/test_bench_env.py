"""The env benchmark runs and ends with one parseable JSON line (its numbers are not asserted)."""

from __future__ import annotations

import json

import pytest

from rawmpc_lit.bench.__main__ import main

KEYS = {
    "raster_ms",
    "occupancy_grid_ms",
    "raster_speedup",
    "raster_speedup_roundabout",
    "raw_steps_per_s",
    "wrapped_steps_per_s",
    "vector_steps_per_s",
}


@pytest.mark.slow
def test_bench_env_quick_json(capsys) -> None:
    assert main(["env", "--quick", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    results = json.loads(out[-1])
    assert KEYS <= set(results)
    assert all(results[key] > 0 for key in KEYS)
