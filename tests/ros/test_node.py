"""What both ROS nodes share: real-time scheduling of their loop threads."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from pyclik.errors import InvalidInputError
from pyclik.ros._node import ask_for_realtime, check_priority


def test_priorities_outside_0_to_99_are_refused_by_name() -> None:
    assert check_priority("loop_priority", 0) == 0
    assert check_priority("loop_priority", 99) == 99
    with pytest.raises(InvalidInputError, match=r"parameter loop_priority: expected 0 .* got 100"):
        check_priority("loop_priority", 100)
    with pytest.raises(InvalidInputError, match=r"parameter physics_priority: .* got -1"):
        check_priority("physics_priority", -1)


def test_priority_0_keeps_ordinary_scheduling() -> None:
    assert ask_for_realtime(0) == "ordinary scheduling"
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_the_thread_alone_gets_sched_fifo_and_what_it_starts_does_not() -> None:
    results: dict[str, object] = {}

    def loop_thread() -> None:
        results["words"] = ask_for_realtime(10)
        results["policy"] = os.sched_getscheduler(0)
        started = threading.Thread(
            target=lambda: results.setdefault("thread", os.sched_getscheduler(0))
        )
        started.start()
        started.join()
        child = subprocess.run(
            [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
            capture_output=True,
            text=True,
            check=True,
        )
        results["process"] = int(child.stdout)

    worker = threading.Thread(target=loop_thread)
    worker.start()
    worker.join()
    words = str(results["words"])
    if words.startswith("ordinary scheduling (SCHED_FIFO priority 10 refused"):
        # No CAP_SYS_NICE here: the documented fallback, and the loop runs on.
        assert results["policy"] == os.SCHED_OTHER
        return
    assert words == "SCHED_FIFO priority 10"
    assert results["policy"] == os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
    # Neither a thread nor a process started from the loop thread preempts the machine.
    assert results["thread"] == os.SCHED_OTHER
    assert results["process"] == os.SCHED_OTHER
    # The calling (test) thread was never changed.
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
