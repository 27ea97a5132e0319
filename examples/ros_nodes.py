"""ROS 2: the simulated hardware node and the CLIK controller node run a motion (needs pyclik[ros]).

Starts ``pyclik ros sim-hw`` (the humanoid's arms behind first-order servos, publishing
/joint_states) and ``pyclik ros controller`` (the CLIK loop at 100 Hz: joint states in,
position references out), which runs motions/waypoints.yaml once the joint states arrive
and logs one CSV per arm. Both stay on this machine: a ROS domain of their own
(``--domain``), discovery on localhost only. On a real robot the controller runs alone,
with an arms file for its arm (``pyclik ros controller --arms``).

    python ros_nodes.py [OUT] [--motion FILE] [--domain ID]   # writes OUT/ros_nodes.png
"""

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from pyclik import plot_run
from pyclik.sim.runlog import read_run_csv

TIMEOUT = 120.0
"""Longest wait for the motion to finish [s]: the first start compiles the controller."""


def start(name: str, args: list[str], out: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """``pyclik ARGS`` as a process, its output in OUT/NAME.log."""
    with (out / f"{name}.log").open("w") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "pyclik", *args],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
        )


def stop(process: subprocess.Popen[bytes]) -> None:
    """Ctrl-C, as in a terminal; killed if it has not stopped after 10 s."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def main() -> None:
    """Run both nodes until the motion has finished, print the result, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the logs and figure")
    default = Path(__file__).parent / "motions" / "waypoints.yaml"
    parser.add_argument("--motion", default=str(default), help="motion file")
    parser.add_argument("--domain", type=int, default=os.getpid() % 100 + 1, help="ROS_DOMAIN_ID")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = os.environ | {
        "ROS_DOMAIN_ID": str(args.domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONUNBUFFERED": "1",
    }
    motion = Path(args.motion)
    controller_args = ["ros", "controller", "--motion", str(motion), "--log-dir", str(out)]
    nodes = [start("sim_hw", ["ros", "sim-hw"], out, env)]
    nodes.append(start("controller", controller_args, out, env))
    log = out / "controller.log"
    try:
        deadline = time.monotonic() + TIMEOUT
        finished = None
        while finished is None and time.monotonic() < deadline:
            if any(node.poll() is not None for node in nodes):
                break
            finished = re.search(rf"finished {re.escape(motion.name)} after.*", log.read_text())
            time.sleep(0.1)
    finally:
        for node in reversed(nodes):
            stop(node)
    if finished is None:
        sys.exit(f"ros_nodes: the motion did not finish; see {log} and {out / 'sim_hw.log'}")
    print(finished.group(0))
    run = read_run_csv(out / f"{motion.stem}_right.csv")
    m = run.metrics()
    print(
        f"right arm over ROS: {run.time.shape[0]} cycles, max position error "
        f"{m.position_error_max * 1e3:.3f} mm"
    )
    print(f"Wrote {plot_run(run, out / 'ros_nodes.png', title='Over ROS 2: waypoints')}")


if __name__ == "__main__":
    main()
