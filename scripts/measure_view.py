"""The ROS controller's loop period with and without the browser view, and the view's rate.

Runs examples/motions/dual_arm.yaml (both arms of the paper's humanoid, 8 s at 100 Hz) over
DDS: ``pyclik ros controller`` first (with ``--view`` a headless Chromium page opens the
view before the arms move), then ``pyclik ros sim-hw``, whose first joint state starts the
motion. Prints per run the loop's mean period and p99 jitter (from the controller's
summary files), with the view the scene updates per second the server sent, and with the
page what the browser received and drew over the middle of the motion
(:meth:`pyclik.view.screenshot.Page.count_frames`: websocket frames received, animation
frames drawn, and frames drawn after a new scene update, the updates the page showed).

    .venv/bin/python scripts/measure_view.py --runs 2
    .venv/bin/python scripts/measure_view.py --runs 1 --render-scale 1 0.5
    .venv/bin/python scripts/measure_view.py --render-scale 0.5 \
        --browser-arg=--webgl-antialiasing-mode=none

``--render-scale`` runs the view in Chromium once per scale given (``--render-scale`` of
``pyclik ros controller``: the page's pixels drawn per page pixel; "page" is the page's own
choice); ``--browser-arg`` adds a Chromium switch to the page's browser. ``--levers``
measures instead what limits the browser's frame rate: the view of both arms moving
(samples published at 100 Hz, no control loop) as shipped, then with one thing changed at
a time (the render scale, a smaller page, fewer updates per second, no WebGL antialiasing
in Chromium), and the render scale 0.5 with no antialiasing.

    .venv/bin/python scripts/measure_view.py --levers

The runs' table is written into ``docs/benchmarks.md``, section ``measure_view``
(``--no-write``: printed only); ``--levers`` prints its lines only.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.view.browser import DEFAULT_FPS, BrowserView, Sample
from pyclik.view.screenshot import open_page

ROOT = Path(__file__).resolve().parents[1]
PYCLIK = str(Path(sys.executable).with_name("pyclik"))
MOTION = ROOT / "examples" / "motions" / "dual_arm.yaml"


def wait_for(log: Path, pattern: str, timeout: float) -> re.Match[str]:
    """Wait until ``log`` matches ``pattern``; exit with the log if it does not in time."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = re.search(pattern, log.read_text())
        if found:
            return found
        time.sleep(0.1)
    raise SystemExit(f"no {pattern!r} in {timeout:g} s in {log}:\n{log.read_text()}")


COUNT_SECONDS = 4.0
"""The browser's frames are counted over this long, from 2 s into the 8 s motion [s]."""


def run(
    folder: Path,
    view: bool,
    page: bool,
    domain: int,
    viewport: tuple[int, int],
    render_scale: float | None = None,
    browser_args: tuple[str, ...] = (),
) -> dict[str, float | str]:
    """One motion in ``folder``: the loop's timing and, with ``view``, the view's summary.

    With ``page`` a headless Chromium of ``viewport`` (width, height) [px] shows the view
    meanwhile, on the same two cores, drawing at ``render_scale`` (None: the page's own),
    started with the Chromium switches ``browser_args``, and counts what it receives and
    draws.
    """
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONUNBUFFERED": "1",
    }
    logs = folder / "logs"
    command = ["ros", "controller", "--motion", str(MOTION), "--log-dir", str(logs)]
    if view:
        command += ["--view", "--port", "0"]
        if render_scale is not None:
            command += ["--render-scale", f"{render_scale:g}"]
    controller_log = folder / "controller.log"
    hardware_log = folder / "sim_hw.log"
    browser = ""
    with controller_log.open("w") as out, hardware_log.open("w") as hw_out:
        controller = subprocess.Popen([PYCLIK, *command], env=env, stdout=out, stderr=out)
        hardware = None
        try:
            if page:
                url = wait_for(controller_log, r"view at (http://\S+)", 60.0)[1]
                with open_page(url, *viewport, browser_args=browser_args) as opened:
                    wait_for(controller_log, r"ready:", 60.0)
                    hardware = subprocess.Popen(
                        [PYCLIK, "ros", "sim-hw"], env=env, stdout=hw_out, stderr=hw_out
                    )
                    opened.page.wait_for_timeout(2000.0)
                    browser = opened.count_frames(COUNT_SECONDS).summary()
                    wait_for(controller_log, r"(finished|aborted)", 60.0)
                    opened.page.screenshot()
            else:
                wait_for(controller_log, r"ready:", 60.0)
                hardware = subprocess.Popen(
                    [PYCLIK, "ros", "sim-hw"], env=env, stdout=hw_out, stderr=hw_out
                )
                wait_for(controller_log, r"(finished|aborted)", 60.0)
        finally:
            for process in (controller, hardware):
                if process is not None:
                    process.send_signal(signal.SIGINT)
                    process.wait(timeout=10.0)
    (summary,) = sorted(logs.glob("*_right_summary.json"))
    numbers = json.loads(summary.read_text())
    result: dict[str, float | str] = {
        "period_ms": numbers["loop_period_mean_s"] * 1e3,
        "jitter_p99_ms": numbers["loop_period_jitter_p99_s"] * 1e3,
    }
    text = controller_log.read_text()
    result["outcome"] = "finished" if re.search(r"\]: finished", text) else "aborted"
    found = re.search(r"view: .*", text)
    if found:
        result["view"] = found[0] + (f"; {browser}" if browser else "")
    return result


NO_MSAA = "--webgl-antialiasing-mode=none"
"""The Chromium switch that turns WebGL's multisampling off (SwiftShader's costliest part)."""

LEVERS: dict[str, dict[str, Any]] = {
    "as shipped": {},
    "render scale 0.75": {"render_scale": 0.75},
    "render scale 0.5": {"render_scale": 0.5},
    "page 480x300": {"viewport": (480, 300)},
    "10 updates/s": {"fps": 10.0},
    "no WebGL MSAA": {"browser_args": (NO_MSAA,)},
    "0.5, no WebGL MSAA": {"render_scale": 0.5, "browser_args": (NO_MSAA,)},
}
"""What ``--levers`` changes, one at a time, from the view as shipped (960 x 600 page)."""


def publish_moving_arms(view: Any, running: threading.Event) -> None:
    """Publish both arms of the humanoid moving, at 100 Hz, until ``running`` is cleared.

    ``view`` is a :class:`BrowserView` or a :class:`~pyclik.view.browser.LiveView`.
    """
    trajectory = ellipse_trajectory(60.0)
    started = time.monotonic()
    while running.is_set():
        t = time.monotonic() - started
        desired = trajectory.sample(min(t, 60.0))
        q = 0.5 * np.sin(np.arange(7) + t)
        samples: Mapping[str, Sample] = {
            "right": (q, desired.position, desired.rotation),
            "left": (-q, None, None),
        }
        view.publish(t, samples)
        time.sleep(0.01)


def gpu_process_cpu() -> float:
    """CPU time [s] used so far by Chromium's GPU processes (where SwiftShader draws)."""
    ticks = 0
    for entry in Path("/proc").iterdir():
        try:
            # Chromium rewrites its command line as one string: no split on NUL.
            arguments = (entry / "cmdline").read_bytes()
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # not a process, or one that has ended
            continue
        if b"--type=gpu-process" in arguments:
            ticks += int(fields[11]) + int(fields[12])  # utime, stime
    return ticks / os.sysconf("SC_CLK_TCK")


def levers(seconds: float) -> None:
    """Print the page's counts and its GPU process's CPU for each of :data:`LEVERS`.

    Args:
        seconds: Time each is counted over [s].
    """
    for label, change in LEVERS.items():
        chains = {side: humanoid_arm(side) for side in ("right", "left")}
        view = BrowserView(
            chains,
            port=0,
            fps=change.get("fps", DEFAULT_FPS),
            render_scale=change.get("render_scale"),
        )
        running = threading.Event()
        running.set()
        publisher = threading.Thread(target=publish_moving_arms, args=(view, running))
        publisher.start()
        try:
            width, height = change.get("viewport", (960, 600))
            extra = change.get("browser_args", ())
            with open_page(view.url, width, height, browser_args=extra) as opened:
                opened.page.wait_for_timeout(3000.0)
                gpu_before = gpu_process_cpu()
                counts = opened.count_frames(seconds)
                gpu = gpu_process_cpu() - gpu_before
        finally:
            running.clear()
            publisher.join()
            view.close()
        per_frame = gpu / counts.frames * 1e3 if counts.frames else float("nan")
        print(
            f"{label:<20}: {counts.summary()}; GPU process {gpu / counts.seconds * 100:.0f} % "
            f"of a core, {per_frame:.1f} ms per frame drawn; {view.summary()}",
            flush=True,
        )


def table(rows: list[tuple[str, dict[str, float | str]]]) -> str:
    """One Markdown row per run: the loop's timing, its outcome, the view's and the page's."""
    lines = [
        "| `measure_view.py` | loop period mean | p99 jitter | outcome | view; in Chromium |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, result in rows:
        lines.append(
            f"| {label} | {result['period_ms']:.3f} ms | {result['jitter_p99_ms']:.2f} ms "
            f"| {result['outcome']} | {result.get('view', '')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Alternate runs without the view, with it and with it shown in Chromium; print each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2, help="runs of each kind")
    parser.add_argument("--viewport", default="960x600", help="the page's size, WIDTHxHEIGHT [px]")
    parser.add_argument(
        "--render-scale",
        nargs="+",
        default=["page"],
        help="render scales of the page, one run in Chromium each ('page': its own choice)",
    )
    parser.add_argument(
        "--browser-arg",
        action="append",
        default=[],
        help="a Chromium switch for the page, e.g. --browser-arg=--webgl-antialiasing-mode=none",
    )
    parser.add_argument(
        "--levers", action="store_true", help="what limits the browser's frame rate (see above)"
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    if args.levers:
        levers(COUNT_SECONDS)
        return
    section = open_section(
        args,
        "measure_view",
        "python scripts/measure_view.py",
        argv,
        packages=("viser", "playwright"),
    )
    width, height = (int(side) for side in args.viewport.split("x"))
    scales = [None if scale == "page" else float(scale) for scale in args.render_scale]
    modes = [(False, False, None), (True, False, None)] + [(True, True, s) for s in scales]
    rows = []
    for index in range(args.runs):
        for mode, (view, page, scale) in enumerate(modes):
            with tempfile.TemporaryDirectory() as folder:
                domain = 50 + (os.getpid() + len(modes) * index + mode) % 40
                result = run(
                    Path(folder),
                    view,
                    page,
                    domain,
                    (width, height),
                    scale,
                    tuple(args.browser_arg),
                )
            label = (
                ("without the view", "`--view`, no page")[mode]
                if mode < 2
                else "`--view` in Chromium, render scale "
                + ("the page's" if scale is None else f"{scale:g}")
            )
            rows.append((label, result))
            print(f"{label}: {result['outcome']}", flush=True)
    browser = " ".join(f"`{switch}`" for switch in args.browser_arg) or "none"
    section.publish(
        table(rows),
        f"{args.runs} runs of each kind, {width} × {height} page; Chromium switches: {browser}.",
    )


if __name__ == "__main__":
    main()
