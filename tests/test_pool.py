from __future__ import annotations

import math
import multiprocessing
import time

import pytest
from helpers import PROC, alive

from rawmpc_lit.eval.pool import unordered


def test_every_item_is_computed_once() -> None:
    assert sorted(unordered(math.factorial, range(8), workers=2)) == [
        math.factorial(n) for n in range(8)
    ]


@pytest.mark.skipif(not PROC.exists(), reason="reads processes from /proc")
def test_a_closed_run_ends_its_running_items_at_once() -> None:
    before = set(multiprocessing.active_children())  # any that another test left running
    results = unordered(time.sleep, [0, 60, 60, 60], workers=2)
    assert next(results) is None  # sleep(0) ended; the workers now hold two sleeps of 60 s
    workers = set(multiprocessing.active_children()) - before
    assert len(workers) == 2
    start = time.perf_counter()
    results.close()
    assert time.perf_counter() - start < 20  # not the 60 s their sleeps would take
    # Read from /proc: ``is_alive`` may still say True of a worker that the executor's own
    # thread has just reaped.
    assert not [worker.pid for worker in workers if alive(worker.pid)]


@pytest.mark.skipif(not PROC.exists(), reason="reads processes from /proc")
def test_an_item_that_fails_stops_the_run_with_its_error() -> None:
    before = set(multiprocessing.active_children())
    results = unordered(math.sqrt, [-1.0, *[4.0] * 6], workers=2)
    with pytest.raises(ValueError, match="math domain error"):
        list(results)
    started = set(multiprocessing.active_children()) - before
    assert not [worker.pid for worker in started if alive(worker.pid)]  # its workers are gone
