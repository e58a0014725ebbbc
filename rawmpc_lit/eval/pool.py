"""Work spread over worker processes that stop at once when their consumer stops.

``concurrent.futures`` leaves a pool's running calls to finish when it shuts down: a stopped
evaluation (Ctrl-C, ``kill <pid>``, a failed route) would wait for the routes its workers hold,
minutes each on highway-v0 or a loaded machine. Here the workers of a stopped run are ended at
once; what they held is lost and a resumed run does it again.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing.connection import wait as wait_for_exits
from typing import Any, TypeVar

Item = TypeVar("Item")
Result = TypeVar("Result")

EXIT_GRACE_S = 5.0
"""How long a terminated worker may take to exit before it is killed."""


def unordered(
    function: Callable[[Item], Result],
    items: Iterable[Item],
    workers: int,
    initializer: Callable[..., None] | None = None,
    initargs: tuple[Any, ...] = (),
) -> Iterator[Result]:
    """``function`` of each of ``items`` in ``workers`` spawned processes (each set up by
    ``initializer(*initargs)``), yielded in the order they end. Closed early, or on an item's
    error, it drops the queued items and ends the running ones."""
    context = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(workers, context, initializer=initializer, initargs=initargs)
    finished = False
    try:
        for future in as_completed([executor.submit(function, item) for item in items]):
            yield future.result()
        finished = True
    finally:
        if finished:
            executor.shutdown(wait=True)
        else:
            _stop_now(executor)


def _stop_now(executor: ProcessPoolExecutor) -> None:
    """Drop ``executor``'s queued calls and end its workers (SIGTERM, then SIGKILL), as
    Python 3.14's ``ProcessPoolExecutor.terminate_workers`` does; 3.11 has no public way."""
    processes = list((executor._processes or {}).values())  # shutdown forgets them
    executor.shutdown(wait=False, cancel_futures=True)
    # A worker's sentinel is ready once it has exited, whichever thread reaps it; ``is_alive``
    # reads True for a worker the executor's manager thread has just reaped, whose pid may
    # then name another process. A worker whose sentinel is not ready still holds its pid.
    for process in processes:
        if not wait_for_exits([process.sentinel], 0):
            process.terminate()
    for process in processes:
        if not wait_for_exits([process.sentinel], EXIT_GRACE_S):
            process.kill()
        process.join()
