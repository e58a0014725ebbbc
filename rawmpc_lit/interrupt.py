"""SIGTERM stops a command as Ctrl-C does.

``kill <pid>``, a scheduler's pre-emption or a container's stop send SIGTERM to the command's
process alone, and its default action ends that process at once. The workers it started then
outlive it: the sweep's joblib workers go on running the jobs they hold, filing results into
the store, and the evaluation's idle route workers wait for work forever. As a
``KeyboardInterrupt`` SIGTERM unwinds instead: the launcher and the evaluation's pool stop
their workers, and a rerun resumes from the stage cache and the results store, as after any stop.
"""

from __future__ import annotations

import signal


def stop_on_sigterm() -> None:
    """Make SIGTERM raise ``KeyboardInterrupt`` in this (the main) process."""
    signal.signal(signal.SIGTERM, signal.default_int_handler)
