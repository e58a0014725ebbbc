"""The buffer benchmark fills the buffer it says and ends with one parseable JSON line (its
timings are not asserted; that its reference format loads: ``test_replay``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rawmpc_lit.bench.__main__ import main
from rawmpc_lit.bench.buffer import laptop_buffer


def test_the_benchmarks_buffer_holds_the_expert_frames_asked_for() -> None:
    buffer = laptop_buffer(frames=90, capacity=120, episodes=1)
    assert (len(buffer), buffer.capacity) == (90, 120)
    assert buffer.bev[:90].any() and not buffer.bev[90:].any()
    assert len(set(buffer.episode[:90])) == 2  # a 60-step episode's 61 frames, then 29 again
    np.testing.assert_array_equal(buffer.bev[61:90], buffer.bev[:29])


@pytest.mark.slow
def test_bench_buffer_quick_json(capsys) -> None:
    assert main(["buffer", "--quick", "--json"]) == 0
    results = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (results["frames"], results["capacity"]) == (600, 2000)
    for key in ("save_s", "reference_save_s", "load_s", "reference_load_s", "size_mb"):
        assert results[key] > 0
