import contextlib
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from helpers import PANDA_URDF, in_mount_namespace
from pyclik import ClikController, JointLimitAvoidance, humanoid_arm, simulate
from pyclik.cli import main
from pyclik.paper import GAINS_KP1, GAINS_KP2, ellipse_trajectory


def test_simulate_flags_match_the_python_api(tmp_path: Path) -> None:
    status = main(
        [
            "simulate",
            "--out",
            str(tmp_path),
            "--gains",
            "kp1",
            "--limit",
            "joint1=0:0.05",
            "--objective",
            "joint_limits",
            "--beta",
            "0.5",
        ]
    )
    assert status == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    arm = humanoid_arm("right").with_limits(
        lower=[0.0] + [-np.inf] * 6, upper=[0.05] + [np.inf] * 6
    )
    controller = ClikController(
        arm, gains=GAINS_KP1, objectives=[JointLimitAvoidance.from_chain(arm, 0.5)]
    )
    expected = simulate(controller, ellipse_trajectory()).metrics()
    assert metrics["position_error_max"] == pytest.approx(expected.position_error_max, rel=1e-12)
    assert metrics["limit_violation_samples"] == expected.limit_violation_samples
    assert (tmp_path / "run.png").stat().st_size > 50_000
    assert len((tmp_path / "timeseries.csv").read_text().splitlines()) == 1002


def test_simulate_with_sns_and_priorities(tmp_path: Path) -> None:
    argv = ["simulate", "--out", str(tmp_path), "--limit", "joint1=0:0.05"]
    argv += ["--velocity-limit", "1", "--solver", "sns", "--priority", "position,orientation"]
    argv += ["--acceleration-limit", "100", "--duration", "3"]
    assert main(argv) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    arm = humanoid_arm("right").with_limits(
        lower=[0.0] + [-np.inf] * 6, upper=[0.05] + [np.inf] * 6, velocity_limits=np.ones(7)
    )
    controller = ClikController(
        arm,
        solver="sns",
        gains=GAINS_KP2,
        priorities=("position", "orientation"),
        acceleration_limit=100.0,
    )
    expected = simulate(controller, ellipse_trajectory(3.0)).metrics()
    assert metrics["position_error_max"] == pytest.approx(expected.position_error_max, rel=1e-12)
    assert metrics["limit_violation_samples"] == 0


def test_mujoco_plant_runs_the_physics_twin_and_records_its_torques(tmp_path: Path) -> None:
    argv = ["simulate", "--plant", "mujoco", "--bandwidth", "20", "--duration", "1"]
    # The ellipse in 1 s is more than 20 rad/s servos follow within 1 cm: degraded, exit 1.
    assert main([*argv, "--out", str(tmp_path)]) == 1
    assert main([*argv, "--out", str(tmp_path), "--keep-going"]) == 0
    record = json.loads((tmp_path / "metrics.json").read_text())
    assert record["configuration"]["resolved"]["plant"].startswith("MujocoPlant(")
    assert "bandwidth=20 rad/s" in record["configuration"]["resolved"]["plant"]
    physics = record["physics"]
    assert 0 < max(physics["peak_efforts_nm"]) <= min(physics["torque_limits_nm"])
    lines = (tmp_path / "timeseries.csv").read_text().splitlines()
    assert len(lines) == 1 + 101


def test_twin_writes_its_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "twin"
    assert main(["twin", "--out", str(out), "--duration", "1"]) == 0
    assert {path.name for path in out.iterdir()} == {"twin.md", "twin.json", "twin.png"}
    printed = capsys.readouterr().out
    assert "hard: SNS, position before orientation: max ‖p_d − p‖" in printed
    assert "Real-time factor" in printed


def test_flags_override_the_config_file(tmp_path: Path) -> None:
    config = tmp_path / "sim.yaml"
    config.write_text("trajectory: {duration: 2}\ncontroller: {solver: dls}\n")
    assert (
        main(["simulate", "--config", str(config), "--out", str(tmp_path), "--duration", "1"]) == 0
    )
    lines = (tmp_path / "timeseries.csv").read_text().splitlines()
    assert len(lines) == 1 + 101  # 1 s at 100 Hz, not the file's 2 s


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["simulate", "--limit", "joint1=zero:1"], "limits.joint1[0]: expected a number or"),
        (
            ["simulate", "--limit", f"joint1={'-' * 1000}1:1"],
            "limits.joint1[0]: expected a number or an expression of pi (e.g. pi/2) of at most "
            "100 characters, got 1,001",
        ),
        (
            ["simulate", "--limit", f"joint1=0:{'+'.join(['1'] * 100_000)}"],
            "limits.joint1[1]: expected a number or an expression of pi (e.g. pi/2) of at most "
            "100 characters, got 199,999",
        ),
        (["simulate", "--limit", "joint1=0"], "--limit: expected JOINT=LOWER:UPPER"),
        (["simulate", "--gains", "1", "2", "3"], "--gains: expected kp1, kp2, one number or six"),
        (["simulate", "--gains", "fast"], "--gains: expected kp1, kp2"),
        (["tune", "--seed", "-1"], "--seed: expected an integer ≥ 0, got -1"),
        (["simulate", "--rate", "fast"], "--rate: invalid float value"),
        (["simulate", "--beta", "3"], "--beta: has no effect without --objective"),
        (
            ["simulate", "--bandwidth", "3"],
            "--bandwidth: has no effect without --plant servo or mujoco",
        ),
        (["simulate", "--solver", "pinv", "--damping-sq", "0.1"], "--damping-sq: has no effect"),
        (["simulate", "--priority", "pose"], "--priority: has no effect without --solver sns"),
        (["simulate", "--acceleration-limit", "3"], "--acceleration-limit: has no effect"),
        (["simulate", "--pace", "computed"], "--pace: has no effect without --view"),
        (
            ["simulate", "--duration", "-3"],
            "trajectory.duration: duration [s]: expected a positive",
        ),
        (["simulate", "--config", "/nonexistent/sim.yaml"], "/nonexistent/sim.yaml: cannot read"),
        (
            ["simulate", "--rate", "1e-6"],
            "simulation.rate_hz: rate_hz [Hz] 1e-06 over duration [s] 10: one sample, at t = 0",
        ),
        (["simulate", "--duration", "1e300"], "1e+302 samples; expected at most 2^53"),
        # A run held in memory whole (the twin) is refused by its memory, a streamed one
        # (every solver on the ideal or servo plant) by the CSV its disk cannot hold.
        (
            ["simulate", "--plant", "mujoco", "--time", "1e12"],
            "run: 1e+12 s at 100 Hz: 100,000,000,000,001 samples would hold",
        ),
        (
            ["simulate", "--solver", "qp", "--time", "1e12"],
            "run: would write 78 PB of CSV, on a disk with",
        ),
        (
            ["simulate", "--rate", "1e9"],
            "run: would write 7.8 TB of CSV, on a disk with",
        ),
    ],
)
def test_errors_are_one_line_and_status_2(
    argv: list[str], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with contextlib.suppress(SystemExit):
        assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("pyclik: error: ")
    assert expected in err
    assert "Traceback" not in err


def test_malformed_yaml_names_the_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  arm: [right\n")
    assert main(["simulate", "--config", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err
    assert "line 3" in err


def test_objective_needs_beta(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--objective", "manipulability"])
    assert info.value.code == 2
    assert "--objective needs --beta" in capsys.readouterr().err


def test_reproduce_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--out", str(tmp_path), "--no-sweep"]) == 0
    out = capsys.readouterr().out
    for key in ("1a", "1b", "1c", "2", "3"):
        assert f" {key}  " in out
    assert (tmp_path / "report.md").exists()
    payload = json.loads((tmp_path / "metrics.json").read_text())
    assert payload["claim3_sweep"] == []


def test_reproduce_out_is_replaced_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "metrics.json").write_text("the last run")

    def broken(result: object) -> str:
        raise OSError("disk full")

    # report.md is written last: by then the new figures and metrics.json exist.
    monkeypatch.setattr("pyclik.paper.report.render_report", broken)
    argv = ["reproduce", "--out", str(out), "--no-sweep", "--no-floor", "--duration", "2"]
    assert main(argv) == 2
    error = capsys.readouterr().err.splitlines()[-1]
    assert error == f"pyclik: error: --out {out}: cannot write (disk full)"
    assert sorted(path.name for path in out.iterdir()) == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "the last run"
    assert [path.name for path in tmp_path.iterdir()] == ["results"]


def test_console_script_help() -> None:
    script = Path(sys.executable).parent / "pyclik"
    result = subprocess.run([str(script), "--help"], capture_output=True, text=True, check=True)
    assert "reproduce" in result.stdout
    assert "simulate" in result.stdout


def test_plot_reads_run_csvs_back(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name, solver in (("a", "dls"), ("b", "pinv")):
        assert (
            main(["simulate", "--out", str(tmp_path / name), "--duration", "1", "--solver", solver])
            == 0
        )
    first, second = tmp_path / "a" / "timeseries.csv", tmp_path / "b" / "timeseries.csv"
    assert main(["plot", str(first)]) == 0
    assert (tmp_path / "a" / "timeseries.png").stat().st_size > 50_000
    out = tmp_path / "both.png"
    assert main(["plot", str(first), str(second), "--out", str(out)]) == 0
    assert out.stat().st_size > 50_000
    capsys.readouterr()
    assert main(["plot", str(first), str(first), str(first)]) == 2
    assert "expected one or two CSV files, got 3" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "none.csv")]) == 2
    assert "none.csv: cannot read the file" in capsys.readouterr().err


def test_ros_parameters_need_name_and_value(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ros", "sim-hw", "-p", "rate_hz=200"]) == 2
    assert (
        "-p: expected NAME:=VALUE (e.g. rate_hz:=200), got 'rate_hz=200'" in capsys.readouterr().err
    )


@pytest.mark.parametrize("node", ["sim-hw", "controller"])
@pytest.mark.parametrize(
    "content",
    [bytes(range(256)) * 8, "arms: {caf\xe9: 1}\n".encode("latin-1")],
    ids=["binary", "latin-1"],
)
def test_ros_arms_file_that_is_not_text_is_one_line_error(
    node: str, content: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arms = tmp_path / "arms.yaml"
    arms.write_bytes(content)
    assert main(["ros", node, "--arms", str(arms)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pyclik: error: {arms}: expected ")
    assert err.count("\n") == 1


TARGET = ["--position", "0.3", "0", "0", "--rpy", "0", "0", "0"]


@pytest.mark.parametrize(
    "argv",
    [
        ["ik", "--model", "/dev/zero", *TARGET],
        ["ik", "--urdf", "/dev/zero", "--base", "a", "--tip", "b", *TARGET],
        ["simulate", "--config", "/dev/zero", "--out", "never"],
        ["simulate", "--urdf", "/dev/zero", "--base", "a", "--tip", "b", "--out", "never"],
        ["view", "--model", "/dev/zero", "run"],
        ["ros", "sim-hw", "--arms", "/dev/zero"],
        ["ros", "controller", "--arms", "/dev/zero"],
        ["ros", "controller", "--motion", "/dev/zero"],
    ],
    ids=lambda argv: " ".join(argv[:3]),
)
def test_a_device_as_a_users_file_is_one_line_error(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == "pyclik: error: /dev/zero: expected a regular file, got a character device\n"


@pytest.mark.parametrize("pipe", ["stdin", "fifo"])
def test_a_pipe_as_the_config_is_refused_unread(pipe: str, tmp_path: Path) -> None:
    if pipe == "stdin":
        # 5 MB of blank lines, which would parse as an empty (valid) config.
        config, given = "/dev/stdin", b"\n" * 5_000_000
    else:
        # No writer ever opens it: a reader that waits for one would wait for ever.
        config, given = str(tmp_path / "fifo"), b""
        os.mkfifo(config)
    argv = ["simulate", "--config", config, "--duration", "0.1", "--out", str(tmp_path / "run")]
    # The timeout only keeps a regression from hanging the suite.
    done = subprocess.run(
        [sys.executable, "-m", "pyclik.cli", *argv], input=given, capture_output=True, timeout=600
    )
    assert done.returncode == 2
    assert done.stderr == f"pyclik: error: {config}: expected a regular file, got a pipe\n".encode()
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("links", "axis", "message"),
    [
        ("a c", "0 0 1", "joint 'j1': its child link 'b' is not declared"),
        ("a b c", "0 1", "joint 'j1': <axis> xyz: expected 3 finite numbers, got '0 1'"),
    ],
    ids=["undeclared link", "axis of two numbers"],
)
def test_a_defective_urdf_is_one_line_error(
    links: str, axis: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    declared = "".join(f'<link name="{link}"/>' for link in links.split())
    joints = "".join(
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="{xyz}"/><limit lower="-1" upper="1" velocity="1"/></joint>'
        for name, parent, child, xyz in (("j1", "a", "b", axis), ("j2", "b", "c", "0 0 1"))
    )
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(f'<robot name="arm">{declared}{joints}</robot>')
    assert main(["ik", "--urdf", str(urdf), "--base", "a", "--tip", "c", *TARGET]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pyclik: error: {urdf}: line 1: ")
    assert message in err
    assert err.count("\n") == 1


def test_limit_takes_expressions_of_pi(tmp_path: Path) -> None:
    argv = ["simulate", "--out", str(tmp_path), "--duration", "1", "--limit", "joint1=-pi/2:pi/2"]
    assert main(argv) == 0
    resolved = json.loads((tmp_path / "metrics.json").read_text())["configuration"]["resolved"]
    assert resolved["upper_limits"][0] == pytest.approx(np.pi / 2)


def test_a_diverged_run_exits_1_unless_kept_going(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["simulate", "--out", str(tmp_path), "--gains", "300", "--duration", "2"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "K_p·dt = 300 1/s × 0.01 s = 3" in captured.err
    assert "Verdict: diverged" in captured.out
    assert "normalised" in captured.out
    assert "distance max" in captured.out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["verdict"]["verdict"] == "diverged"
    assert metrics["pyclik_version"]
    assert metrics["written_at"]
    assert metrics["configuration"]["resolved"]["gains"] == [300.0] * 6
    assert main([*argv, "--keep-going"]) == 0


def test_warnings_for_q0_outside_a_limit_and_a_far_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "sim.yaml"
    config.write_text(
        "model: {limits: {joint1: [0.1, 0.2]}}\n"
        "simulation: {q0: [0, 0, 0, 0.5, 0, 0, 0]}\ntrajectory: {duration: 1}\n"
    )
    main(["simulate", "--config", str(config), "--out", str(tmp_path / "a"), "--keep-going"])
    err = capsys.readouterr().err
    assert "q0: joint1 = 0 rad is outside its limit [0.1, 0.2] rad" in err
    assert "the trajectory starts" in err
    assert "start: current" in err
    argv = ["--out", str(tmp_path / "b"), "--start", "current", "--keep-going"]
    main(["simulate", "--config", str(config), *argv])
    assert "the trajectory starts" not in capsys.readouterr().err


def test_out_is_checked_before_the_run_and_replaced_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    file = tmp_path / "file"
    file.write_text("")
    for out in (file, file / "below"):
        assert main(["simulate", "--out", str(out)]) == 2
        assert capsys.readouterr().err.count("\n") == 1
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--duration", "1"]) == 0
    before = (out / "metrics.json").read_text()

    def broken(self: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("pyclik.sim.simulation.SimulationResult.csv_rows", broken)
    capsys.readouterr()
    assert main(["simulate", "--out", str(out), "--duration", "2"]) == 2
    assert capsys.readouterr().err == f"pyclik: error: --out {out}: cannot write (disk full)\n"
    assert (out / "metrics.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "run"]


def test_plot_out_names_what_it_writes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--out", str(tmp_path / "run"), "--duration", "1"]) == 0
    csv_file = str(tmp_path / "run" / "timeseries.csv")
    capsys.readouterr()
    assert main(["plot", csv_file, "--out", str(tmp_path / "out.txt")]) == 2
    assert not (tmp_path / "out.txt").exists()
    assert main(["plot", csv_file, "--out", str(tmp_path / "name")]) == 0
    assert f"Wrote {tmp_path / 'name.png'}" in capsys.readouterr().out
    assert (tmp_path / "name.png").stat().st_size > 0


@pytest.mark.parametrize("command", ["help", "simulate", "view", "simulate-view"])
def test_a_closed_pipe_exits_quietly(command: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    if command == "view":
        assert main(["simulate", "--duration", "0.2", "--out", str(run), "--keep-going"]) == 0
    argv = {
        "help": ["--help"],
        "simulate": ["simulate", "--duration", "0.2", "--out", str(run)],
        # Serves until Ctrl-C: the closed pipe is its only way out.
        "view": ["view", str(run), "--port", "0"],
        "simulate-view": [
            "simulate",
            "--duration",
            "0.2",
            "--out",
            str(run),
            "--view",
            "--port",
            "0",
        ],
    }[command]
    # The read end is closed before pyclik starts, so its first write to stdout surely fails
    # (``pyclik … | head -c 1`` races: head may still be reading).
    read, write = os.pipe()
    os.close(read)
    try:
        piped = subprocess.run(
            [sys.executable, "-m", "pyclik.cli", *argv],
            stdout=write,
            stderr=subprocess.PIPE,
            check=False,
            timeout=120.0,
        )
    finally:
        os.close(write)
    assert piped.returncode in ((0, 141) if command in ("help", "simulate") else (141,))
    # The view, closed on the way out, says what it drew; nothing else is said.
    closed = (
        rb"pyclik simulate: view: \d+ scene updates[^\n]*\n" if command == "simulate-view" else b""
    )
    assert re.fullmatch(closed, piped.stderr), piped.stderr


def test_ctrl_c_exits_quietly() -> None:
    script = (
        "import pyclik.cli as c\n"
        "def stop(args): raise KeyboardInterrupt\n"
        "c._plot = stop\n"
        "import sys; sys.exit(c.main(['plot', 'x.csv']))"
    )
    interrupted = subprocess.run([sys.executable, "-c", script], capture_output=True)
    assert interrupted.returncode == 130
    assert b"Traceback" not in interrupted.stderr


PYCLIK = [sys.executable, "-m", "pyclik.cli"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_during_simulate_leaves_the_old_run_and_no_temporary_folder(
    signum: signal.Signals, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("the old run")
    running = simulate_signalled_mid_run(out, 3600.0, signum, signal.SIG_DFL)
    stderr = running.communicate(timeout=600)[1]
    assert running.returncode == 128 + signum
    assert b"Traceback" not in stderr
    assert os.listdir(tmp_path) == ["run"]
    assert os.listdir(out) == ["metrics.json"]


def simulate_signalled_mid_run(
    out: Path, duration: float, signum: signal.Signals, disposition: signal.Handlers
) -> subprocess.Popen[bytes]:
    """``pyclik simulate`` of ``duration`` [s] into ``out``, sent ``signum`` mid-run.

    The command starts with ``disposition`` for ``signum``, whatever this process has: a
    suite run under ``nohup`` would otherwise hand its ignored SIGHUP on.
    """
    command = [*PYCLIK, "simulate", "--duration", f"{duration:g}", "--out", str(out)]
    running = subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signum, disposition),
    )
    # Signalled once it writes its series (into a temporary folder beside --out).
    while not any(out.parent.glob(f".{out.name}.new-*/timeseries.csv")):
        assert running.poll() is None
        time.sleep(0.05)
    assert running.poll() is None, "ended before it could be signalled"
    running.send_signal(signum)
    return running


def test_a_hangup_ignored_by_the_caller_stays_ignored(tmp_path: Path) -> None:
    # As under nohup: the run goes on to its end and replaces the old one.
    out = tmp_path / "run"
    running = simulate_signalled_mid_run(out, 600.0, signal.SIGHUP, signal.SIG_IGN)
    stderr = running.communicate(timeout=600)[1]
    assert running.returncode == 0, stderr
    assert os.listdir(tmp_path) == ["run"]
    assert sorted(os.listdir(out)) == ["metrics.json", "run.png", "timeseries.csv"]
    last = (out / "timeseries.csv").read_bytes().rstrip().rsplit(b"\n", 1)[1]
    assert float(last.split(b",")[0]) == 600.0


@pytest.mark.parametrize("command", ["simulate", "plot"])
def test_a_full_disk_is_one_line_and_leaves_nothing_on_it(command: str, tmp_path: Path) -> None:
    disk, listing = tmp_path / "disk", tmp_path / "listing"
    disk.mkdir()
    if command == "simulate":
        out = disk / "run"
        # A short run: its CSV fits the disk's free space as checked up front, its figure
        # does not, so the full disk is met while writing.
        argv = ["simulate", "--duration", "0.05", "--out", str(out)]
    else:
        assert main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "run")]) == 0
        out = disk / "plot.png"
        argv = ["plot", str(tmp_path / "run" / "timeseries.csv"), "--out", str(out)]
    # A 16 kB tmpfs: the figure (60 kB) does not fit.
    full = shlex.quote(str(disk))
    script = f"mount -t tmpfs -o size=16k tmpfs {full} && {shlex.join([*PYCLIK, *argv])}"
    script += f"; status=$?; ls -A {full} > {shlex.quote(str(listing))}; exit $status"
    done = subprocess.run(in_mount_namespace(script), capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"pyclik: error: --out {out}: cannot write (No space left on device)\n"
    assert listing.read_text() == ""


def test_stdout_on_a_full_device_is_one_line() -> None:
    command = [*PYCLIK, "ik", "--position", "0.3", "-0.4", "-0.1", "--rpy", "0", "1.57", "0"]
    with open("/dev/full", "w") as full:
        done = subprocess.run(command, stdout=full, stderr=subprocess.PIPE, text=True)
    assert done.returncode == 2
    assert done.stderr == "pyclik: error: cannot write the output (No space left on device)\n"


def _unwritable_folder(tmp_path: Path) -> Path:
    """A folder this process cannot write in (root writes anywhere but in /proc/sys)."""
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o500)
    if os.access(folder, os.W_OK):
        folder = Path("/proc/sys")
    if not folder.is_dir() or os.access(folder, os.W_OK):
        pytest.skip("no folder this process cannot write in")
    return folder


@pytest.mark.parametrize(
    ("command", "compute"),
    [
        (["simulate"], "pyclik.sim.stream.simulate_to_csv"),
        (["reproduce"], "pyclik.paper.reproduce.reproduce"),
        (["tune"], "pyclik.tuning.tune"),
    ],
    ids=["simulate", "reproduce", "tune"],
)
def test_out_is_checked_before_any_compute(
    command: list[str],
    compute: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def computed(*args: object, **kwargs: object) -> None:
        raise AssertionError("computed before checking --out")

    monkeypatch.setattr(compute, computed)
    file = tmp_path / "file"
    file.write_text("")
    unwritable = _unwritable_folder(tmp_path)
    for out, message in (
        (file, "expected a folder, got a file"),
        (file / "below", f"{file} is a file, not a folder"),
        (unwritable / "run", f"cannot write in {unwritable}"),
    ):
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err == f"pyclik: error: --out {out}: {message}\n"


def test_help_loads_no_numerical_library() -> None:
    # What keeps ``pyclik --help`` fast (0.06 s of CPU; numpy, numba and matplotlib take 1 s).
    script = (
        "import sys\n"
        "from pyclik.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print([m for m in ('numpy', 'numba', 'matplotlib', 'yaml') if m in sys.modules])"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.stdout.splitlines()[-1] == "[]"


def test_time_is_the_simulated_time_and_duration_the_trajectory_period(tmp_path: Path) -> None:
    argv = ["simulate", "--out", str(tmp_path), "--duration", "1", "--time", "3"]
    assert main(argv) == 0
    rows = (tmp_path / "timeseries.csv").read_text().splitlines()[1:]
    assert len(rows) == 301  # 3 s at 100 Hz and t = 0
    resolved = json.loads((tmp_path / "metrics.json").read_text())["configuration"]["resolved"]
    assert resolved["trajectory_duration_s"] == 1.0
    assert resolved["simulated_time_s"] == 3.0
    # Past T = 1 s the target holds its end pose.
    last = np.array([float(value) for value in rows[-1].split(",")[1:7]])
    middle = np.array([float(value) for value in rows[150].split(",")[1:7]])
    np.testing.assert_array_equal(last[0::2], middle[0::2])


class _Terminal:
    """A stderr that says it is a terminal and keeps what is written."""

    def __init__(self) -> None:
        self.text = ""

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> None:
        self.text += text

    def flush(self) -> None:
        pass


def test_progress_bar_shows_only_on_a_terminal_and_after_a_while(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from pyclik.output import ProgressBar

    ProgressBar("simulate", "steps")(5, 10)  # not a terminal
    assert capsys.readouterr().err == ""
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    bar = ProgressBar("simulate", "steps")
    bar(1_000, 600_001)
    assert terminal.text == ""  # a short task prints nothing
    bar.started -= ProgressBar.DELAY
    bar(300_000, 600_001)
    assert terminal.text.endswith("] 300,000/600,001 steps")
    bar(600_001, 600_001)
    assert terminal.text.endswith(f"[{'#' * 30}] 600,001/600,001 steps\n")


def test_ik_prints_a_solution_that_reaches_the_target(capsys: pytest.CaptureFixture[str]) -> None:
    from pyclik.config import BUILTIN_MODEL, load_model
    from pyclik.geometry.rotations import quaternion_matrix
    from pyclik.robot.kinematics import forward_kinematics

    chain = load_model(BUILTIN_MODEL)["left_arm"]
    argv = ["ik", "--chain", "left_arm", "--position", "0.3", "0.4", "-0.1"]
    assert main([*argv, "--quaternion", "0.7", "0", "0.7", "0.1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("left_arm: solved, position error")
    q = [float(line.split()[1]) for line in out.splitlines()[1:]]
    pose = forward_kinematics(chain, q)
    # Within the tolerances (1e-6 m, 1e-5 rad), plus the rounding to 9 decimals.
    np.testing.assert_allclose(pose.position, [0.3, 0.4, -0.1], atol=1.1e-6)
    np.testing.assert_allclose(pose.rotation, quaternion_matrix(0.7, 0, 0.7, 0.1), atol=1.1e-5)


def test_ik_failure_is_one_line_and_status_1(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ik", "--position", "3", "0", "0", "--rpy", "0", "0", "0"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("pyclik: ik: no solution for right_arm within 1e-06 m")
    assert captured.err.count("\n") == 1
    assert main(["ik", "--position", "0", "0", "0", "--quaternion", "0", "0", "0", "0"]) == 2
    assert "quaternion: expected finite numbers, not all zero" in capsys.readouterr().err


def write_ik_targets(path: Path, count: int, unreachable: bool = False) -> None:
    """``count`` tool poses of the right arm at seeded configurations, as pyclik ik reads them."""
    from pyclik.robot.kinematics import forward_kinematics

    arm = humanoid_arm("right")
    rng = np.random.default_rng(4)
    lines = ["x,y,z,qw,qx,qy,qz"]
    for q in rng.uniform(-1.2, 1.2, (count, arm.dof)):
        pose = forward_kinematics(arm, q)
        w = np.sqrt(max(1.0 + np.trace(pose.rotation), 1e-12)) / 2.0
        r = pose.rotation
        axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (4.0 * w)
        position = [5.0, 0.0, 0.0] if unreachable else pose.position
        lines.append(",".join(repr(float(v)) for v in (*position, w, *axis)))
    path.write_text("\n".join(lines) + "\n")


def test_ik_over_a_target_file_writes_one_answer_per_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pyclik.cli import _read_ik_targets
    from pyclik.config import BUILTIN_MODEL, load_model
    from pyclik.control.ik import solve_ik_batch

    targets, out = tmp_path / "targets.csv", tmp_path / "answers.csv"
    write_ik_targets(targets, 30)
    assert main(["ik", "--targets", str(targets), "--out", str(out), "--chunk-targets", "7"]) == 0
    assert capsys.readouterr().out.startswith("right_arm: 30 of 30 targets solved")
    lines = out.read_text().splitlines()
    assert lines[0].endswith(",success,position_error_m,angle_error_rad")
    answers = np.array([[float(cell) for cell in line.split(",")] for line in lines[1:]])
    expected = solve_ik_batch(load_model(BUILTIN_MODEL)["right_arm"], _read_ik_targets(targets))
    # Chunks of 7 give what one batch gives, to the last bit (repr round-trips a float).
    assert answers[:, :7].tobytes() == expected.q.tobytes()
    assert answers[:, 7].tolist() == [1.0] * 30


def test_ik_over_a_target_file_refuses_bad_rows_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    targets, out = tmp_path / "targets.csv", tmp_path / "answers.csv"
    cases = [
        ("x,y,z\n1,2,3\n", "line 1: expected the header x,y,z,qw,qx,qy,qz, got 'x,y,z'"),
        ("x,y,z,qw,qx,qy,qz\n0.1,0,0,1,0,0\n", "line 2: expected 7 finite numbers"),
        ("x,y,z,qw,qx,qy,qz\n\n0.1,0,0,nan,0,0,0\n", "line 3: expected 7 finite numbers"),
        ("x,y,z,qw,qx,qy,qz\n0.1,0,0,0,0,0,0\n", "line 2: quaternion: expected finite"),
        ("x,y,z,qw,qx,qy,qz\n", "expected at least one target after the header"),
    ]
    for text, expected in cases:
        targets.write_text(text)
        assert main(["ik", "--targets", str(targets), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert expected in err, err
        assert err.count("\n") == 1
    assert not out.exists()
    write_ik_targets(targets, 3, unreachable=True)
    assert main(["ik", "--targets", str(targets), "--out", str(out), "--restarts", "2"]) == 1
    assert "3 of 3 targets without a solution" in capsys.readouterr().err
    assert [line.split(",")[7] for line in out.read_text().splitlines()[1:]] == ["0"] * 3
    assert main(["ik", "--targets", str(targets)]) == 2
    assert "--targets: expected --out FILE.csv" in capsys.readouterr().err
    assert main([*IK, "--rpy", "0", "0", "0", "--cluster", "local"]) == 2
    assert "--cluster: expected with --targets FILE" in capsys.readouterr().err


IK = ["ik", "--position", "0.3", "-0.4", "-0.1"]


@pytest.mark.parametrize(
    ("argv", "config", "expected"),
    [
        ([*IK, "--rpy", "inf", "0", "0"], None, "rpy: expected finite angles [rad], got inf 0.0"),
        ([*IK, "--quaternion", "nan", "0", "0", "1"], None, "quaternion: expected finite"),
        (["simulate"], "trajectory: {path: circle, radius: 1e308}", "within ±1e+150 m, got"),
        (["simulate"], "trajectory: {center: [1e308, 0, 0]}", "center [m]: expected values"),
        (["simulate"], "trajectory: {semi_axes: [1e308, 0.05]}", "semi_axis_a [m]: expected"),
        (["simulate"], "trajectory: {path: line, end: [-1e200, 0, 0]}", "end (P_f) [m]:"),
    ],
)
def test_huge_and_non_finite_numbers_are_one_line_with_no_numpy_warning(
    argv: list[str],
    config: str | None,
    expected: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    if config is not None:
        (tmp_path / "sim.yaml").write_text(config + "\n")
        argv = [*argv, "--config", str(tmp_path / "sim.yaml"), "--out", str(tmp_path / "run")]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(argv) == 2
    assert [str(warning.message) for warning in caught] == []
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert expected in err


def test_a_huge_quaternion_is_the_same_rotation_and_a_huge_speed_limit_warns_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([*IK, "--quaternion", "0", "1e308", "1e308", "0"]) == 0
        huge = capsys.readouterr().out
        assert main([*IK, "--quaternion", "0", "1", "1", "0"]) == 0
        assert capsys.readouterr().out == huge
        argv = ["simulate", "--velocity-limit", "1e308", "--duration", "0.5"]
        assert main([*argv, "--out", str(tmp_path)]) == 0
    assert [str(warning.message) for warning in caught] == []


@pytest.mark.parametrize("path", ["line", "ellipse", "circle"])
def test_simulate_a_urdf_arm(tmp_path: Path, path: str) -> None:
    argv = ["simulate", "--out", str(tmp_path), "--urdf", str(PANDA_URDF)]
    argv += ["--base", "panda_link0", "--tip", "panda_hand", "--path", path, "--duration", "2"]
    assert main(argv) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["verdict"]["verdict"] == "tracked"
    assert metrics["limit_violation_samples"] == 0
    # The task starts at the tool (no initial error) and a 2 s path stays within millimetres.
    assert metrics["position_error_max"] < 5e-3
    assert metrics["configuration"]["resolved"]["joints"][0] == "panda_joint1"
    assert (tmp_path / "run.png").stat().st_size > 50_000


def test_ik_on_a_urdf_arm(capsys: pytest.CaptureFixture[str]) -> None:
    from pyclik.robot.chain import SerialChain
    from pyclik.robot.kinematics import forward_kinematics

    chain = SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")
    target = forward_kinematics(chain, (chain.lower + chain.upper) / 2.0 + 0.1)
    argv = ["ik", "--urdf", str(PANDA_URDF), "--base", "panda_link0", "--tip", "panda_hand"]
    argv += ["--position", *(repr(float(x)) for x in target.position)]
    roll = np.arctan2(target.rotation[2, 1], target.rotation[2, 2])
    pitch = -np.arcsin(target.rotation[2, 0])
    yaw = np.arctan2(target.rotation[1, 0], target.rotation[0, 0])
    assert main([*argv, "--rpy", *(repr(float(a)) for a in (roll, pitch, yaw))]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[0] == "panda_joint1"
    q = np.array([float(line.split()[1]) for line in lines[1:]])
    assert np.all((q >= chain.lower) & (q <= chain.upper))
    np.testing.assert_allclose(forward_kinematics(chain, q).position, target.position, atol=1.1e-6)
    assert main([*argv[:3], "--position", "0", "0", "0", "--rpy", "0", "0", "0"]) == 2
    assert "--urdf: expected --base LINK and --tip LINK" in capsys.readouterr().err


def test_an_infinite_limit_is_written_as_standard_json_and_read_back(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--time", "0.5", "--velocity-limit", "inf"]) == 0

    def refuse(constant: str) -> None:
        raise AssertionError(f"metrics.json holds {constant}, which JSON lacks")

    record = json.loads((out / "metrics.json").read_text(), parse_constant=refuse)
    assert record["configuration"]["settings"]["model"]["velocity_limits"] == "inf"
    # The settings rebuild the run's model, as pyclik animate and view do.
    assert main(["animate", str(out), "--out", str(tmp_path / "still.png")]) == 0


@pytest.fixture(scope="module")
def broken_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, str]]:
    """``pyclik simulate`` folders broken in one way each: the folder and the error expected."""
    base = tmp_path_factory.mktemp("runs")
    good = base / "good"
    assert main(["simulate", "--out", str(good), "--duration", "0.5"]) == 0
    lines = (good / "timeseries.csv").read_text().splitlines()
    metrics = (good / "metrics.json").read_text()
    fields = lines[5].split(",")
    fields[1] = "nan"
    cases = {
        "nan": ([*lines[:5], ",".join(fields), *lines[6:]], metrics, "line 6: 'desired_x_m'"),
        "reversed": ([lines[0], *reversed(lines[1:])], metrics, "line 3: 'time_s'"),
        "truncated metrics": (lines, metrics[:200], "metrics.json: line "),
        "no configuration": (lines, '{"verdict": {}}', "metrics.json: configuration.settings"),
    }
    folders = {}
    for name, (csv_lines, json_text, expected) in cases.items():
        folder = base / name.replace(" ", "_")
        folder.mkdir()
        (folder / "timeseries.csv").write_text("\n".join(csv_lines) + "\n")
        (folder / "metrics.json").write_text(json_text)
        folders[name] = (folder, expected)
    return folders


@pytest.mark.parametrize(
    ("command", "case"),
    [
        *(
            (command, case)
            for command in ("plot", "animate", "view")
            for case in ("nan", "reversed")
        ),
        # plot reads the CSV alone; view and animate the folder's metrics.json for the arm.
        *(
            (command, case)
            for command in ("animate", "view")
            for case in ("truncated metrics", "no configuration")
        ),
    ],
)
def test_a_broken_run_is_one_line_naming_the_file_and_line(
    command: str, case: str, broken_runs: dict[str, tuple[Path, str]], tmp_path: Path
) -> None:
    folder, expected = broken_runs[case]
    target = folder / "timeseries.csv" if command == "plot" else folder
    out = {"plot": ["--out", str(tmp_path / "run.png")], "animate": ["--out", "run.gif"]}
    # A subprocess with a timeout: view serves until Ctrl-C once it has read the runs.
    done = subprocess.run(
        [sys.executable, "-m", "pyclik.cli", command, str(target), *out.get(command, [])],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert done.stderr.startswith(f"pyclik: error: {folder}")
    assert expected in done.stderr


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["animate", "run", "--out", "a.gif", "--fps", "nan"],
            "--fps: expected a finite number > 0",
        ),
        (
            ["animate", "run", "--out", "a.gif", "--fps", "inf"],
            "--fps: expected a finite number > 0",
        ),
        (["animate", "run", "--out", "a.gif", "--fps", "0"], "--fps: expected a finite number > 0"),
        (
            ["animate", "run", "--out", "a.png", "--time", "nan"],
            "--time: expected a finite number ≥ 0",
        ),
        (
            ["animate", "run", "--out", "a.png", "--time", "-1"],
            "--time: expected a finite number ≥ 0",
        ),
        (["view", "run", "--time=-inf"], "--time: expected a finite number ≥ 0"),
        (["view", "run", "--render-scale", "nan"], "--render-scale: expected a finite number > 0"),
        (["view", "run", "--time", "soon"], "--time: expected a number ≥ 0, got 'soon'"),
    ],
)
def test_numbers_of_flags_are_finite_and_checked_as_they_are_parsed(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"argument {expected}" in err


@pytest.fixture
def taken_port() -> Iterator[int]:
    """A loopback port some other socket listens on."""
    import socket

    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        yield listener.getsockname()[1]


@pytest.mark.parametrize(
    "command",
    [["view", "RUN"], ["simulate", "--view", "--duration", "0.2"], ["ros", "controller", "--view"]],
    ids=["view", "simulate", "ros controller"],
)
@pytest.mark.parametrize("address", ["port 99999", "port in use", "host not here"])
def test_an_address_the_view_cannot_serve_on_is_one_line_before_anything_starts(
    command: list[str], address: str, taken_port: int, tmp_path: Path
) -> None:
    flags = {
        "port 99999": (["--port", "99999"], "--port: expected a TCP port in 0-65535, got 99999"),
        "port in use": (
            ["--port", str(taken_port)],
            f"cannot serve on 127.0.0.1:{taken_port} (Address already in use)",
        ),
        # TEST-NET-1 (RFC 5737): no interface of this computer has it; binding sends nothing.
        "host not here": (["--host", "192.0.2.1"], "cannot serve on 192.0.2.1:8080"),
    }
    given, expected = flags[address]
    run = tmp_path / "run.csv"
    run.write_text("time_s\n0\n")
    argv = [str(run) if part == "RUN" else part for part in command]
    if command[0] == "simulate":
        argv += ["--out", str(tmp_path / "out")]
    # A subprocess with a timeout: viser waited for ever for a server thread that had failed.
    done = subprocess.run(
        [sys.executable, "-m", "pyclik.cli", *argv, *given],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert expected in done.stderr
    assert not (tmp_path / "out").exists()


def test_set2_under_hard_limits_is_limited_and_exits_0_a_crossed_limit_degraded_and_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    limit = ["--limit", "joint1=0:0.05"]
    hard = ["--solver", "sns", "--priority", "position,orientation", "--velocity-limit", "1"]
    assert main(["simulate", "--out", str(tmp_path / "hard"), *limit, *hard]) == 0
    out = capsys.readouterr().out
    assert "Verdict: limited" in out
    assert "orientation (level 2 of 2) gave way to the limits: scaled down to 0.1" in out
    assert "position, orientation within tolerance; every limit held" in out
    verdict = json.loads((tmp_path / "hard" / "metrics.json").read_text())["verdict"]
    assert verdict["verdict"] == "limited"
    assert list(verdict["gave_way"]) == ["orientation"]
    # The soft method lets θ1 leave [0, 0.05] rad: a run that did not track exits 1.
    soft = ["simulate", "--out", str(tmp_path / "soft"), *limit]
    argv = [*soft, "--objective", "joint_limits", "--beta", "0.5"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert "Verdict: degraded" in out
    assert "samples past a position limit" in out
    assert main([*argv, "--keep-going"]) == 0


def test_limit_margin_auto_keeps_the_twin_inside_the_limit_the_servos_passed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The issue's run: SNS on the twin with θ1 in [0, 0.05] rad; the servos' overshoot
    # takes θ1 past its limit, which the verdict says.
    argv = ["simulate", "--plant", "mujoco", "--solver", "sns", "--limit", "joint1=0:0.05"]
    argv += ["--priority", "position,orientation", "--velocity-limit", "1"]
    assert main([*argv, "--out", str(tmp_path / "plain")]) == 1
    out = capsys.readouterr().out
    assert "Verdict: degraded" in out
    assert "samples past a position limit" in out
    # Planned inside the margin the twin measures on this run, the arm stays inside.
    assert main([*argv, "--out", str(tmp_path / "auto"), "--limit-margin", "auto"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"Limit margin 0\.\d+ mrad \(calibrated on the physics twin\)", out)
    assert "limit violations 0 samples" in out
    assert "Verdict: limited" in out
    record = json.loads((tmp_path / "auto" / "metrics.json").read_text())
    assert record["limit_margin"]["calibrated"] is True
    margin = record["limit_margin"]["rad"]
    assert 0.0 < margin < 1e-3
    assert record["limit_margin"]["arm_lower_limits"][0] == 0.0
    assert record["configuration"]["resolved"]["lower_limits"][0] == pytest.approx(margin)
    assert record["configuration"]["resolved"]["q0"][0] == pytest.approx(margin)
    lowest = record["physics"]["lowest_positions_rad"][0]
    assert lowest >= 0.0
    # A given margin, in rad, on the ideal plant.
    ideal = [argv[0], *argv[3:], "--out", str(tmp_path / "rad")]
    assert main([*ideal, "--limit-margin", "1e-4"]) == 0
    assert "Limit margin 0.1 mrad (given)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--limit-margin", "-1"], "argument --limit-margin: expected auto or a margin >= 0"),
        (["--limit-margin", "auto"], "model.limit_margin: auto calibrates the margin on the "),
        (
            ["--limit-margin", "0.03", "--limit", "joint1=0:0.05"],
            "model.limit_margin: expected a margin that leaves joint1 a range",
        ),
    ],
)
def test_a_bad_limit_margin_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    try:
        status = main(["simulate", "--out", str(tmp_path), *flags])
    except SystemExit as exc:  # argparse's own errors
        status = exc.code  # type: ignore[assignment]
    assert status == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
