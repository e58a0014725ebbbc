"""A stage's lock: one holder at a time."""

from __future__ import annotations

import threading
import time

from rawmpc_lit.stages import exclusive


def test_a_second_holder_waits_until_the_first_lets_go(tmp_path) -> None:
    order: list[str] = []
    entered = threading.Event()

    def second() -> None:
        entered.wait()
        with exclusive(tmp_path / "stage"):
            order.append("second in")

    thread = threading.Thread(target=second)
    thread.start()
    with exclusive(tmp_path / "stage"):
        entered.set()
        time.sleep(0.3)  # the other thread is blocked on the lock meanwhile
        order.append("first out")
    thread.join(timeout=10)
    assert order == ["first out", "second in"]
