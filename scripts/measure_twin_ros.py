"""How many physics arms run in real time behind ROS 2: sim-hw on MuJoCo and the controller.

For each N of ``--arms``: writes a model file of N copies of the paper's humanoid right
arm (joints ``a<k>_joint1 …``, the shipped model file's limits) and an arms file naming
them, starts ``pyclik ros sim-hw --physics mujoco`` (1 kHz physics, every arm in one
MuJoCo model) and ``pyclik ros controller`` over DDS on this machine's loopback, and runs
the paper's ellipse (from P_i, R_i; ``--seconds`` per lap) on every arm at once. Prints
per N:

* the physics' real-time factor (simulated time / wall time) and the share of its 1 kHz
  periods whose step came late (in a later period), with the largest lag (sim-hw's
  ``physics timing`` line, over the node's whole run);
* each process's CPU use while the motion ran, in % of one core (from /proc);
* the controller's loop period mean and p99 jitter, and the largest normalised position
  error over the arms (from the controller's summary files);
* the load average before and after.

    .venv/bin/python scripts/measure_twin_ros.py --arms 1 5 8 --seconds 10

About 25 s per N on the 2-core machine. The table is written into ``docs/benchmarks.md``,
section ``measure_twin_ros`` (``--no-write``: printed only).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.config import BUILTIN_MODEL

ROOT = Path(__file__).resolve().parents[1]
PYCLIK = str(Path(sys.executable).with_name("pyclik"))
ELLIPSE = ROOT / "examples" / "motions" / "paper_ellipse.yaml"
TICKS = os.sysconf("SC_CLK_TCK")


def wait_for(
    log: Path, pattern: str, timeout: float, process: subprocess.Popen[bytes] | None = None
) -> re.Match[str]:
    """Wait until ``log`` matches ``pattern``; exit with the log if it does not in time.

    Also exits at once if ``process`` ends first.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = re.search(pattern, log.read_text())
        if found:
            return found
        if process is not None and process.poll() is not None:
            break
        time.sleep(0.05)
    raise SystemExit(f"no {pattern!r} in {timeout:g} s in {log}:\n{log.read_text()}")


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of process ``pid`` and all its threads so far [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def write_inputs(folder: Path, arms: int, seconds: float) -> tuple[Path, Path]:
    """The model, arms and motion files of ``arms`` humanoid right arms; (arms, motion)."""
    arm = yaml.safe_load(BUILTIN_MODEL.read_text())["chains"]["right_arm"]
    chains = {}
    for k in range(arms):
        joints = [{**joint, "name": f"a{k}_{joint['name']}"} for joint in arm["joints"]]
        chains[f"a{k}_arm"] = {**arm, "joints": joints}
    (folder / "model.yaml").write_text(yaml.safe_dump({"chains": chains}))
    arms_file = folder / "arms.yaml"
    arms_file.write_text(
        yaml.safe_dump({"arms": {f"a{k}": {"model": {"file": "model.yaml"}} for k in range(arms)}})
    )
    lap = yaml.safe_load(ELLIPSE.read_text())["right"]
    lap["segments"][0]["duration"] = seconds
    motion = folder / "ellipses.yaml"
    # Copies: the same object under every arm would be written as a YAML alias.
    motion.write_text(yaml.safe_dump({f"a{k}": copy.deepcopy(lap) for k in range(arms)}))
    return arms_file, motion


def measure(
    folder: Path, arms: int, seconds: float, domain: int, rate_hz: float | None
) -> dict[str, Any]:
    """One run of ``arms`` arms in ``folder``; the numbers the module docstring lists."""
    arms_file, motion = write_inputs(folder, arms, seconds)
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONUNBUFFERED": "1",
    }
    logs = folder / "runs"
    hardware_log, controller_log = folder / "sim_hw.log", folder / "controller.log"
    load_before = os.getloadavg()
    processes: list[subprocess.Popen[bytes]] = []
    with hardware_log.open("w") as hw_out, controller_log.open("w") as out:
        try:
            hardware = subprocess.Popen(
                [PYCLIK, "ros", "sim-hw", "--physics", "mujoco", "--arms", str(arms_file)]
                + ([] if rate_hz is None else ["-p", f"rate_hz:={rate_hz:g}"]),
                env=env,
                stdout=hw_out,
                stderr=hw_out,
            )
            processes.append(hardware)
            wait_for(hardware_log, r"ready:", 60.0, hardware)
            controller = subprocess.Popen(
                [
                    PYCLIK,
                    "ros",
                    "controller",
                    *("--arms", str(arms_file), "--motion", str(motion)),
                    "--log-dir",
                    str(logs),
                ],
                env=env,
                stdout=out,
                stderr=out,
            )
            processes.append(controller)
            # A cold numba cache takes minutes.
            wait_for(controller_log, r"started ellipses\.yaml", 300.0, controller)
            started = time.monotonic(), cpu_seconds(hardware.pid), cpu_seconds(controller.pid)
            wait_for(controller_log, r"(finished|aborted|refused)", seconds + 60.0, controller)
            ended = time.monotonic(), cpu_seconds(hardware.pid), cpu_seconds(controller.pid)
        finally:
            for process in reversed(processes):
                process.send_signal(signal.SIGINT)
                process.wait(timeout=15.0)
    timing = wait_for(
        hardware_log,
        r"real-time factor ([\d.]+)\); (\d+) late \(([\d.]+) %\), largest lag ([\d.]+) ms",
        5.0,
    )
    wall = ended[0] - started[0]
    summaries = [json.loads(path.read_text()) for path in sorted(logs.glob("*_summary.json"))]
    if len(summaries) != arms or any(s["outcome"] != "finished" for s in summaries):
        raise SystemExit(f"{arms} arms: the motion did not finish:\n{controller_log.read_text()}")
    return {
        "arms": arms,
        "real_time_factor": float(timing[1]),
        "late_periods": int(timing[2]),
        "late_percent": float(timing[3]),
        "largest_lag_ms": float(timing[4]),
        "sim_hw_cpu_percent": 100.0 * (ended[1] - started[1]) / wall,
        "controller_cpu_percent": 100.0 * (ended[2] - started[2]) / wall,
        "loop_period_mean_ms": summaries[0]["loop_period_mean_s"] * 1e3,
        "loop_jitter_p99_ms": summaries[0]["loop_period_jitter_p99_s"] * 1e3,
        "position_error_max_mm": [s["position_error_max_m"] * 1e3 for s in summaries],
        "load_before": load_before[0],
        "load_after": os.getloadavg()[0],
    }


def table(results: list[dict[str, Any]]) -> str:
    """One Markdown row per N of :func:`measure`'s numbers."""
    lines = [
        "| N arms | real-time factor | late periods | largest lag | CPU sim-hw | CPU controller "
        "| loop period mean / p99 jitter | max error | load average before → after |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for result in results:
        lines.append(
            f"| {result['arms']} | {result['real_time_factor']:.4f} "
            f"| {result['late_percent']:.3f} % | {result['largest_lag_ms']:.2f} ms "
            f"| {result['sim_hw_cpu_percent']:.0f} % | {result['controller_cpu_percent']:.0f} % "
            f"| {result['loop_period_mean_ms']:.3f} / {result['loop_jitter_p99_ms']:.2f} ms "
            f"| {max(result['position_error_max_mm']):.2f} mm "
            f"| {result['load_before']:.1f} → {result['load_after']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Measure each N of ``--arms`` in turn; print the table and write it into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", type=int, nargs="+", default=[1, 5, 8], help="arm counts N")
    parser.add_argument("--seconds", type=float, default=10.0, help="duration of the ellipse")
    parser.add_argument(
        "--rate-hz", type=float, help="rate of /joint_states (default sim-hw's, 500 Hz)"
    )
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "measure_twin_ros", "python scripts/measure_twin_ros.py", argv, packages=("mujoco",)
    )
    results = []
    for index, arms in enumerate(args.arms):
        with tempfile.TemporaryDirectory() as folder:
            domain = 1 + (os.getpid() + index) % 100
            result = measure(Path(folder), arms, args.seconds, domain, args.rate_hz)
        results.append(result)
        print(f"N = {arms}: measured", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    section.publish(
        table(results),
        f"Each arm draws the ellipse in {args.seconds:g} s over DDS; the CPU in % of one core.",
    )


if __name__ == "__main__":
    main()
