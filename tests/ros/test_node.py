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


SIGNALLED_IN_A_CALLBACK = """
import os, signal
from pyclik.ros._node import open_node, spin

done = []
with open_node("signalled", [], {}) as node:
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        done.append("after the signal")
    node.create_timer(0.01, callback)
    spin(node)
print(done, signal.getsignal(signal.SIGINT) is signal.default_int_handler)
"""


def test_a_signal_during_a_callback_lets_it_finish_and_ends_the_spin() -> None:
    pytest.importorskip("rclpy")
    # A KeyboardInterrupt raised where the signal lands would stop the callback half-way or,
    # inside rclpy's bindings, come out as a RuntimeError: the spin ends after the work.
    child = subprocess.run(
        [sys.executable, "-c", SIGNALLED_IN_A_CALLBACK],
        capture_output=True,
        text=True,
        timeout=60.0,
    )
    assert child.returncode == 0, child.stderr
    assert child.stdout.split() == ["['after", "the", "signal']", "True"], child.stderr
