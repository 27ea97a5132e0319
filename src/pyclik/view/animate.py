"""Animations of runs without a browser: ``pyclik animate RUN.csv --out run.mp4|gif``.

The elements of the browser view (:mod:`pyclik.view.scene`) in matplotlib 3-D: the arm's
links, its joints coloured by their limit state, the desired path (whole, faint) and the
actual path so far, the desired and actual tool frames. One panel per group of arms, side
by side (``pyclik reproduce`` puts Set 2's soft and hard-limit runs next to each other).

Fast because nothing is redrawn that does not move: the axes, panes and the desired path
are drawn once and kept as a bitmap; each frame restores it and draws only the moving
artists (their data changed with ``set_data_3d``), then hands the pixels to the encoder:
pillow for a GIF, an ``ffmpeg`` executable for an MP4 (the system's, or the
``imageio-ffmpeg`` package's).
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pyclik.errors import PyclikError
from pyclik.view.scene import (
    ACTUAL_PATH_COLOUR,
    DESIRED_PATH_COLOUR,
    LIMIT_COLOURS,
    LIMIT_SIZES,
    LINK_COLOUR,
    ArmTrack,
    bounds,
    frame_rate_stride,
)

FORMATS = (".gif", ".mp4", ".png")
"""File types :func:`animate` writes: a PNG is one still frame."""

DEFAULT_FPS = 20.0
"""Frames per second of an animation [1/s]: a 10 s run is 200 frames."""

FFMPEG_HINT = "apt-get install ffmpeg, or pip install imageio-ffmpeg; or write a .gif"

_AXES = ("tab:red", "tab:green", "tab:blue")
_JOINT_SIZE = 30.0
"""Marker area of a free joint [pt²]."""


def _rgb(colour: Sequence[int] | np.ndarray) -> tuple[float, ...]:
    return tuple(float(c) / 255.0 for c in colour)


def ffmpeg_executable() -> str | None:
    """The ``ffmpeg`` on the PATH, else imageio-ffmpeg's, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return None
    executable: str = imageio_ffmpeg.get_ffmpeg_exe()
    return executable


class _Panel:
    """The moving artists of one panel: per arm its links, joints, paths and tool frames."""

    def __init__(self, axes: Any, tracks: Sequence[ArmTrack], title: str) -> None:
        self.axes = axes
        self.tracks = tracks
        centre, half = bounds(tracks)
        for setter, c in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), centre, strict=True):
            setter(c - half, c + half)
        axes.set_box_aspect((1.0, 1.0, 1.0))
        axes.set_title(title, fontsize=9)
        axes.set_xlabel("x [m]", fontsize=7)
        axes.set_ylabel("y [m]", fontsize=7)
        axes.set_zlabel("z [m]", fontsize=7)
        axes.tick_params(labelsize=6)
        axes.view_init(elev=20.0, azim=-60.0)
        self.length = 0.15 * half
        self.artists: list[list[Any]] = []
        for track in tracks:
            d = track.desired_positions
            axes.plot(d[:, 0], d[:, 1], d[:, 2], color=_rgb(DESIRED_PATH_COLOUR), lw=0.8, ls="--")
            links = axes.plot([], [], [], color=_rgb(LINK_COLOUR), lw=3.0, animated=True)[0]
            path = axes.plot([], [], [], color=_rgb(ACTUAL_PATH_COLOUR), lw=1.2, animated=True)[0]
            frames = [
                axes.plot([], [], [], color=colour, lw=lw, animated=True)[0]
                for lw in (1.0, 2.0)
                for colour in _AXES
            ]
            joints = axes.scatter([], [], [], s=_JOINT_SIZE, depthshade=False, animated=True)
            self.artists.append([links, path, joints, *frames])

    def update(self, t: float) -> list[Any]:
        """Move every artist to time ``t`` [s]; return them, to be drawn."""
        moved = []
        for track, (links, path, joints, *frames) in zip(self.tracks, self.artists, strict=True):
            k = track.index(t)
            points = track.points[k]
            links.set_data_3d(points[:, 0], points[:, 1], points[:, 2])
            actual = track.actual_positions[: k + 1]
            path.set_data_3d(actual[:, 0], actual[:, 1], actual[:, 2])
            joint_points = points[1:-1]
            joints._offsets3d = (joint_points[:, 0], joint_points[:, 1], joint_points[:, 2])
            joints.set_color(LIMIT_COLOURS[track.states[k]] / 255.0)
            joints.set_sizes(_JOINT_SIZE * LIMIT_SIZES[track.states[k]] ** 2)
            poses = (
                (track.desired_positions[k], track.desired_rotations[k]),
                (track.actual_positions[k], track.actual_rotations[k]),
            )
            for index, line in enumerate(frames):
                origin, rotation = poses[index // 3]
                tip = origin + self.length * rotation[:, index % 3]
                line.set_data_3d([origin[0], tip[0]], [origin[1], tip[1]], [origin[2], tip[2]])
            moved += [links, path, joints, *frames]
        return moved


def render_frames(
    panels: Sequence[tuple[str, Sequence[ArmTrack]]],
    fps: float = DEFAULT_FPS,
    width: int = 640,
    height: int = 480,
    at: float | None = None,
) -> tuple[list[np.ndarray], float]:
    """The frames of an animation: RGB images (height, width, 3), and their rate [1/s].

    Args:
        panels: Per panel, its title and the arms drawn in it.
        fps: Frames per second wanted; the frames are every k-th sample of the runs,
            so the rate returned is the runs' sample rate over k.
        width: Image width [px].
        height: Image height [px].
        at: Only the frame at this time [s] (a still, for a PNG).

    Raises:
        PyclikError: No panel, or a panel without an arm.
    """
    if not panels or any(not tracks for _, tracks in panels):
        raise PyclikError("animate: expected at least one panel, each with at least one run")
    first = panels[0][1][0]
    stride = frame_rate_stride(first.time, fps)
    times = first.time[::stride]
    end = max(float(t.time[-1]) for _, tracks in panels for t in tracks)
    if times[-1] < end:
        times = np.append(times, end)
    if at is not None:
        times = np.array([at])
    period = float(first.time[1] - first.time[0]) * stride if first.time.shape[0] > 1 else 1.0
    dpi = 100
    # A figure of its own canvas, not pyplot's: files only, no display, nothing to close.
    figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas: Any = FigureCanvasAgg(figure)  # matplotlib's Agg backend is untyped
    cells = [figure.add_subplot(1, len(panels), i + 1, projection="3d") for i in range(len(panels))]
    built = [
        _Panel(axes, tracks, title) for axes, (title, tracks) in zip(cells, panels, strict=True)
    ]
    clock = figure.text(0.01, 0.01, "", fontsize=8, animated=True)
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)
    frames = []
    for t in times:
        canvas.restore_region(background)
        for panel in built:
            for artist in panel.update(float(t)):
                # Axes3D.draw projects its collections before drawing them; alone, the
                # joints' scatter must be projected here.
                if hasattr(artist, "do_3d_projection"):
                    artist.do_3d_projection()
                panel.axes.draw_artist(artist)
        clock.set_text(f"t = {t:5.2f} s")
        figure.draw_artist(clock)
        frames.append(np.asarray(canvas.buffer_rgba())[:, :, :3].copy())
    return frames, 1.0 / period


def write_animation(frames: Sequence[np.ndarray], fps: float, out: Path) -> None:
    """Encode ``frames`` at ``fps`` [1/s] into ``out``: .gif (pillow), .mp4 (ffmpeg), .png.

    A PNG holds the first frame only (see ``at`` of :func:`render_frames`).

    Raises:
        PyclikError: The suffix is neither, or an MP4 is asked for with no ffmpeg.
    """
    suffix = out.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        Image.fromarray(frames[0]).save(out, format="PNG")
        return
    if suffix == ".gif":
        from PIL import Image

        # One palette for all frames, from the first, middle and last (the paths and the
        # joints' limit colours appear only later): a palette per frame costs more than
        # drawing the frame.
        sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]])
        palette = Image.fromarray(sample).quantize(colors=64, method=Image.Quantize.FASTOCTREE)
        first, *images = [
            Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE)
            for frame in frames
        ]
        first.save(
            out,
            format="GIF",
            save_all=True,
            append_images=images,
            duration=round(1000.0 / fps),
            loop=0,
        )
        return
    if suffix != ".mp4":
        raise PyclikError(
            f"--out {out}: expected a file ending in {', '.join(FORMATS)}, got {out.suffix!r}"
        )
    ffmpeg = ffmpeg_executable()
    if ffmpeg is None:
        raise PyclikError(f"--out {out}: an MP4 needs ffmpeg, which was not found: {FFMPEG_HINT}")
    height, width = frames[0].shape[:2]
    command = [
        ffmpeg, "-y", "-loglevel", "error",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps:g}",
        "-i", "-",
        "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p", str(out),
    ]  # fmt: skip
    encoder = subprocess.run(
        command, input=b"".join(f.tobytes() for f in frames), capture_output=True
    )
    if encoder.returncode != 0:
        raise PyclikError(f"--out {out}: ffmpeg failed: {encoder.stderr.decode().strip()}")


def animate(
    panels: Sequence[tuple[str, Sequence[ArmTrack]]],
    out: Path,
    fps: float = DEFAULT_FPS,
    width: int = 640,
    height: int = 480,
    at: float | None = None,
) -> int:
    """Render ``panels`` (see :func:`render_frames`) into ``out``; return the frame count.

    A PNG ``out`` is the still at ``at`` [s], default the middle of the runs.
    """
    if out.suffix.lower() == ".png" and at is None:
        at = max(float(t.time[-1]) for _, tracks in panels for t in tracks) / 2.0
    frames, rate = render_frames(panels, fps, width, height, at)
    write_animation(frames, rate, out)
    return len(frames)
