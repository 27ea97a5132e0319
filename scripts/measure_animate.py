"""``pyclik animate`` of a 10 s Panda run with its URDF meshes, beside the same run as links.

Simulates example-robot-data's Panda (``pyclik simulate --urdf``, the ellipse, 10 s at
100 Hz) into a temporary folder, then animates it at 20 frames per second (201 frames,
640 × 480) as ``pyclik animate`` does: once with the meshes the run's ``metrics.json``
leads to, once with the same chain without them (the links). Prints per case the time to
load and simplify the meshes, to draw the frames and to encode the file, and the total;
the cases alternate, ``--repeats`` times, so the load on the machine falls on both. The
table is written into ``docs/benchmarks.md``, section ``measure_animate`` (``--no-write``:
printed only).

    .venv/bin/python scripts/measure_animate.py
    .venv/bin/python scripts/measure_animate.py --repeats 3 --out run.mp4
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import validate_urdf  # the script beside this one (Python puts its folder on the path)
from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.cli import main as pyclik
from pyclik.view import animate as animation
from pyclik.view.scene import ArmTrack, load_meshes, load_tracks

PANDA = validate_urdf.robots_folder() / "panda_description/urdf/panda.urdf"

PACKAGES = ("matplotlib", "trimesh", "pillow", "imageio-ffmpeg", "example-robot-data")
"""What draws, loads the meshes and encodes, whose versions the table's heading names."""


def measure(track: ArmTrack, out: Path) -> dict[str, float]:
    """Seconds to load the meshes, draw the frames, encode them, in all."""
    started = time.perf_counter()
    load_meshes(track.chain)
    loaded = time.perf_counter()
    # render_frames loads the meshes itself: its time, less the load above, is the drawing
    # (of every frame here, held for the encoder, which otherwise draws each as it takes it).
    lazy, rate = animation.render_frames([("", [track])])
    frames = list(lazy)
    drawn = time.perf_counter()
    animation.write_animation(frames, rate, out)
    done = time.perf_counter()
    load = loaded - started
    return {
        "meshes": load,
        "frames": drawn - loaded - load,
        "encode": done - drawn,
        "total": done - loaded,
        "count": float(len(frames)),
    }


def table(results: dict[str, list[dict[str, float]]]) -> str:
    """The medians of each case's times as a Markdown table [s]."""
    lines = [
        "| case | load meshes | frames | encode | total |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for name, runs in results.items():
        median = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
        lines.append(
            f"| {name} | {median['meshes']:.2f} s | {median['frames']:.2f} s "
            f"| {median['encode']:.2f} s | {median['total']:.2f} s |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Simulate the run, animate it both ways, print the medians and write them."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2, help="runs of each case (default 2)")
    parser.add_argument("--out", default="run.gif", help="file type written: run.gif or run.mp4")
    parser.add_argument("--seconds", type=float, default=10.0, help="the run's duration [s]")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "measure_animate", "python scripts/measure_animate.py", argv, packages=PACKAGES
    )
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "panda"
        command = ["simulate", "--urdf", str(PANDA), "--base", "panda_link0", "--tip", "panda_hand"]
        command += ["--path", "ellipse", "--duration", f"{args.seconds:g}", "--out", str(run)]
        if pyclik(command) not in (0, 1):
            raise SystemExit("simulate failed")
        (meshes,) = load_tracks([run])
        if not isinstance(meshes, ArmTrack):
            raise SystemExit(f"{run}: expected an arm's run")
        links = dataclasses.replace(meshes, chain=dataclasses.replace(meshes.chain, visuals=()))
        out = Path(folder) / Path(args.out).name
        results: dict[str, list[dict[str, float]]] = {"meshes": [], "links": []}
        for _ in range(args.repeats):
            for name, track in (("meshes", meshes), ("links", links)):
                results[name].append(measure(track, out))
    section.publish(
        table(results),
        f"`pyclik animate` of a {args.seconds:g} s Panda run, "
        f"{int(results['links'][0]['count'])} frames, 640 × 480, {out.suffix}: medians of "
        f"{args.repeats}.",
    )


if __name__ == "__main__":
    main()
