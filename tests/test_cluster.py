"""Chunks over a real Ray cluster on 127.0.0.1: the same results as in this process.

One cluster for the module (Ray takes tens of seconds to start): a head and one worker
node, each of one CPU, started here with ``ray start`` and stopped in the fixture's
``finally`` (``ray stop --force``, then no raylet of this cluster left). The worker node runs
in a session of its own, so that killing that session's processes mid-sweep kills its
raylet and its workers together, as a machine that goes down would.
"""

from __future__ import annotations

import contextlib
import dataclasses
import operator
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import pytest

from pyclik.cluster import EXTRA, LocalExecutor, RayExecutor, chunk_ranges
from pyclik.control.controller import ClikController
from pyclik.control.ik import solve_ik_batch
from pyclik.errors import InvalidInputError
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import forward_kinematics
from pyclik.stress import StressReport, stress_suite
from pyclik.tuning import StudyOptions, TuneResult, factory_from, tune

pytest.importorskip("ray")

RAY = shutil.which("ray", path=str(Path(sys.executable).parent)) or "ray"
"""The ``ray`` command of this environment."""

START_TIMEOUT = 300.0
"""Longest wait for a node to start or stop, on a loaded machine [s]."""


class Suite(TypedDict):
    runs: int
    seed: int
    steps: int
    groups: int


SUITE = Suite(runs=160, seed=5, steps=150, groups=8)
"""A stress suite of 8 chunks, small enough to run here too as the reference."""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def processes() -> Iterator[tuple[int, str]]:
    """``(pid, command line)`` of every process there is."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:  # ended meanwhile
                continue
            yield int(entry.name), command


def raylets(port: int) -> list[int]:
    """Pids of the raylets of the cluster whose head listens on ``port``."""
    return [
        pid
        for pid, command in processes()
        if "raylet" in command.split(" ", 1)[0] and f":{port}" in command
    ]


def session(leader: int, function: str = "") -> list[int]:
    """Pids in the session of ``leader``, or those of its Ray workers running ``function``.

    A node's workers are in process groups of their own, in the session of the node's
    ``ray start``; a worker names itself after the task it runs (``ray::stress_group``).
    """
    found = []
    for pid, command in processes():
        if command.startswith(f"ray::{function}" if function else ""):
            with contextlib.suppress(ProcessLookupError):
                if os.getsid(pid) == leader:
                    found.append(pid)
    return found


def wait_for(condition: Any, what: str, timeout: float = START_TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        time.sleep(0.2)


@dataclasses.dataclass
class Cluster:
    address: str
    executor: RayExecutor
    worker_node: subprocess.Popen[bytes]


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    port = free_port()
    address = f"127.0.0.1:{port}"
    env = dict(os.environ, RAY_AUTH_TOKEN=secrets.token_hex(32))
    worker_node = None
    executor = None
    with pytest.MonkeyPatch.context() as patch:
        # The driver (this process) shows the cluster's token as its nodes do.
        patch.setenv("RAY_AUTH_TOKEN", env["RAY_AUTH_TOKEN"])
        try:
            head = [RAY, "start", "--head", f"--port={port}", "--num-cpus=1"]
            head += ["--include-dashboard=false", "--disable-usage-stats"]
            subprocess.run(head, env=env, check=True, capture_output=True, timeout=START_TIMEOUT)
            worker_node = subprocess.Popen(
                [RAY, "start", f"--address={address}", "--num-cpus=1", "--block"],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            executor = RayExecutor(address)
            wait_for(lambda: executor.cpus == 2, "the worker node joined")
            yield Cluster(address, executor, worker_node)
        finally:
            if executor is not None:
                executor.close()
            subprocess.run([RAY, "stop", "--force"], env=env, capture_output=True, check=False)
            if worker_node is not None:
                for pid in session(worker_node.pid):
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)
                worker_node.wait(timeout=START_TIMEOUT)
            wait_for(lambda: not raylets(port), "every raylet of the cluster stopped")


def outcome(report: StressReport) -> dict[str, Any]:
    """Everything a report found, its timings left out."""
    found = dataclasses.asdict(report)
    del found["batch_time"], found["wall_time"]
    return found


@pytest.fixture(scope="module")
def local_suite() -> StressReport:
    return stress_suite(**SUITE)


def test_local_executor_keeps_chunk_order() -> None:
    done: list[tuple[int, int]] = []
    results = LocalExecutor().map(operator.mul, [(i, 3) for i in range(5)], progress=_record(done))
    assert results == [0, 3, 6, 9, 12]
    assert done == [(i, 5) for i in range(1, 6)]


def test_ik_in_chunks_in_this_process_is_the_one_batch_bit_for_bit() -> None:
    arm, targets = _ik_targets(60)
    whole = solve_ik_batch(arm, targets, random_seed=11)
    chunked = solve_ik_batch(
        arm, targets, random_seed=11, executor=LocalExecutor(), chunk_targets=7
    )
    _assert_same_answers(whole, chunked)


def test_stress_over_the_cluster_is_the_local_run_bit_for_bit(
    cluster: Cluster, local_suite: StressReport
) -> None:
    done: list[tuple[int, int]] = []
    report = stress_suite(**SUITE, executor=cluster.executor, progress=_record(done))
    assert outcome(report) == outcome(local_suite)
    assert report.steps > 0
    assert report.lagged > 0
    assert done == [(i, SUITE["groups"]) for i in range(1, SUITE["groups"] + 1)]


def test_ik_over_the_cluster_is_the_local_batch_bit_for_bit(cluster: Cluster) -> None:
    arm, targets = _ik_targets(120)
    whole = solve_ik_batch(arm, targets, random_seed=3)
    spread = solve_ik_batch(
        arm, targets, random_seed=3, executor=cluster.executor, chunk_targets=25
    )
    _assert_same_answers(whole, spread)
    assert whole.success.any()


@pytest.mark.parametrize("study", [None, StudyOptions(trials=40, batch=40)], ids=["random", "tpe"])
def test_tune_over_the_cluster_is_the_local_search_bit_for_bit(
    cluster: Cluster, study: StudyOptions | None
) -> None:
    # The random search's rounds and a study's batches cut into chunks of 15 runs on the
    # workers, against each in one batch here.
    factory = factory_from(ClikController(humanoid_arm("right"), gains=GAINS_KP2))
    trajectory = ellipse_trajectory(duration=1.0)

    def search(chunk: int, executor: RayExecutor | None = None) -> TuneResult:
        return tune(
            factory,
            trajectory,
            samples=30,
            rounds=2,
            seed=5,
            max_joint_speed=2.0,
            chunk=chunk,
            study=study,
            executor=executor,
        )

    whole = search(1000)
    spread = search(15, cluster.executor)
    # repr: exact for floats, and NaN (a diverged run's errors) equal to NaN.
    assert repr(spread.candidates) == repr(whole.candidates)
    assert len(whole.candidates) == (60 if study is None else 40)
    assert any(candidate.feasible for candidate in whole.candidates)


def test_ik_cli_over_the_cluster_writes_the_local_answers(cluster: Cluster, tmp_path: Path) -> None:
    targets = tmp_path / "targets.csv"
    lines = ["x,y,z,qw,qx,qy,qz"]
    for pose in _ik_targets(40)[1]:
        # A rotation about z by the pose's own yaw, so the quaternion is exact to write.
        yaw = float(np.arctan2(pose[1, 0], pose[0, 0]))
        row = (*pose[:3, 3], np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        lines.append(",".join(repr(float(value)) for value in row))
    targets.write_text("\n".join(lines) + "\n")
    answers = {}
    for name, extra in (("local", []), ("cluster", ["--cluster", cluster.address])):
        out = tmp_path / f"{name}.csv"
        command = [sys.executable, "-m", "pyclik", "ik", "--targets", str(targets)]
        command += ["--out", str(out), "--chunk-targets", "9", "--restarts", "20", *extra]
        result = subprocess.run(command, capture_output=True, text=True, timeout=START_TIMEOUT)
        assert result.returncode in (0, 1), result.stderr
        answers[name] = out.read_bytes()
    assert answers["cluster"] == answers["local"]
    assert answers["local"].count(b"\n") == 41


def test_a_chunks_own_error_comes_back_as_it_is(cluster: Cluster) -> None:
    arm, targets = _ik_targets(4)
    # A PyclikError raised on a worker, not a RayTaskError wrapping its traceback.
    with pytest.raises(InvalidInputError, match=r"^rows: expected at least 1, got 0$"):
        cluster.executor.map(chunk_ranges, [(5, 1, "rows"), (5, 0, "rows")])
    # Bad input is refused before anything goes out, named by its row of the whole batch.
    targets[3, 3, 3] = 2.0
    with pytest.raises(ValueError, match=r"targets\[3\]"):
        solve_ik_batch(arm, targets, executor=cluster.executor, chunk_targets=2)


def test_an_unreachable_address_is_one_line() -> None:
    closed = f"127.0.0.1:{free_port()}"
    for address, expected in ((closed, "cannot connect"), ("nowhere", "HOST:PORT")):
        result = _stress_cli("--cluster", address)
        assert result.returncode == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert address in lines[0]
        assert expected in lines[0]


def test_without_ray_the_suite_runs_here_and_cluster_names_the_extra() -> None:
    # Ray's import fails in this interpreter, as where it is not installed.
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from pyclik.stress import main\n"
        "assert main(['--runs', '12', '--groups', '2', '--steps', '20', '--no-write']) == 0\n"
        "sys.exit(main(['--runs', '12', '--cluster', 'local', '--no-write']))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=START_TIMEOUT
    )
    assert result.returncode == 2, result.stderr
    assert "| position violations | 0 |" in result.stdout
    assert result.stderr.strip().splitlines() == [
        f"error: --cluster: Ray is not installed; install it with {EXTRA}"
    ]


# Heavy: with its own local reference of 48 chunks, about 50 s on a loaded 2-core machine.
@pytest.mark.heavy
def test_a_worker_node_killed_mid_sweep_loses_no_chunk(cluster: Cluster) -> None:
    # Last in the module: the worker node does not come back.
    suite = Suite(runs=480, seed=5, steps=150, groups=48)
    node = cluster.worker_node.pid
    first_done, over = threading.Event(), threading.Event()
    killed: list[int] = []

    def kill_the_worker_node() -> None:
        # Once a chunk has finished, the next one the worker node runs dies with it.
        first_done.wait(START_TIMEOUT)

        def running() -> list[int]:
            return session(node, "stress_group")

        wait_for(lambda: running() or over.is_set(), "a chunk on the worker node or the end")
        killed.extend(running())
        for pid in session(node):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

    done: list[tuple[int, int]] = []

    def record(finished: int, total: int) -> None:
        done.append((finished, total))
        first_done.set()

    killer = threading.Thread(target=kill_the_worker_node)
    killer.start()
    try:
        report = stress_suite(**suite, executor=cluster.executor, progress=record)
    finally:
        first_done.set()
        over.set()
        killer.join()
    assert killed, "the sweep ended before a chunk ran on the worker node"
    assert cluster.worker_node.wait(timeout=START_TIMEOUT) != 0
    assert done == [(i, suite["groups"]) for i in range(1, suite["groups"] + 1)]
    assert outcome(report) == outcome(stress_suite(**suite))


def _record(done: list[tuple[int, int]]) -> Any:
    return lambda finished, total: done.append((finished, total))


def _ik_targets(count: int) -> tuple[Any, np.ndarray]:
    arm = humanoid_arm("right")
    rng = np.random.default_rng(2)
    targets = np.empty((count, 4, 4))
    for index, q in enumerate(rng.uniform(-1.5, 1.5, (count, arm.dof))):
        pose = forward_kinematics(arm, q)
        targets[index] = np.eye(4)
        targets[index, :3, :3] = pose.rotation
        targets[index, :3, 3] = pose.position
    return arm, targets


def _assert_same_answers(first: Any, second: Any) -> None:
    for field in dataclasses.fields(first):
        a, b = getattr(first, field.name), getattr(second, field.name)
        assert (a.dtype, a.shape) == (b.dtype, b.shape), field.name
        assert a.tobytes() == b.tobytes(), field.name


def _stress_cli(*arguments: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "pyclik.stress", "--runs", "10", "--no-write", *arguments]
    return subprocess.run(command, capture_output=True, text=True, timeout=START_TIMEOUT)
