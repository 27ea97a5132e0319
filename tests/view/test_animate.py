from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from pyclik.cli import main
from pyclik.control.controller import ClikController
from pyclik.errors import PyclikError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.sim.simulation import simulate
from pyclik.view.animate import ffmpeg_executable, render_frames, write_animation
from pyclik.view.scene import LINK_COLOUR, ArmTrack


@pytest.fixture(scope="module")
def track() -> ArmTrack:
    arm = humanoid_arm("right")
    return ArmTrack.from_run(arm, simulate(ClikController(arm), ellipse_trajectory(2.0)))


def test_frames_follow_the_run(track: ArmTrack) -> None:
    frames, rate = render_frames([("right", [track])], fps=10.0, width=320, height=240)
    # 2 s at 100 Hz, every 10th sample: t = 0, 0.1, … 2.0.
    assert len(frames) == 21
    assert rate == pytest.approx(10.0)
    assert frames[0].shape == (240, 320, 3)
    link = np.all(np.abs(frames[0].astype(int) - LINK_COLOUR) < 40, axis=2)
    assert link.sum() > 100
    # The arm moves: frames half-way apart differ.
    assert np.any(frames[0] != frames[5])


def test_two_panels_side_by_side(track: ArmTrack) -> None:
    one, _ = render_frames([("a", [track])], fps=5.0, width=400, height=200)
    two, _ = render_frames([("a", [track]), ("b", [track])], fps=5.0, width=400, height=200)
    links = [np.all(np.abs(f[0].astype(int) - LINK_COLOUR) < 40, axis=2) for f in (one, two)]
    # The second panel draws the arm in the right half too.
    assert links[1][:, 200:].sum() > links[0][:, 200:].sum() + 50


def test_gif_and_mp4(track: ArmTrack, tmp_path: Path) -> None:
    frames, rate = render_frames([("", [track])], fps=5.0, width=320, height=240)
    gif = tmp_path / "run.gif"
    write_animation(frames, rate, gif)
    with Image.open(gif) as image:
        assert sum(1 for _ in ImageSequence.Iterator(image)) == len(frames)
        assert image.info["duration"] == 200
    mp4 = tmp_path / "run.mp4"
    if ffmpeg_executable() is None:
        with pytest.raises(PyclikError, match="imageio-ffmpeg"):
            write_animation(frames, rate, mp4)
    else:
        write_animation(frames, rate, mp4)
        assert mp4.read_bytes()[4:8] == b"ftyp"
    with pytest.raises(PyclikError, match=r"expected a file ending in \.gif, \.mp4, \.png"):
        write_animation(frames, rate, tmp_path / "run.avi")


def test_animate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--out", str(tmp_path / "run"), "--duration", "1"]) == 0
    out = tmp_path / "run.gif"
    assert main(["animate", str(tmp_path / "run"), "--out", str(out), "--fps", "10"]) == 0
    assert "Wrote" in capsys.readouterr().out
    with Image.open(out) as image:
        assert sum(1 for _ in ImageSequence.Iterator(image)) == 11
    still = tmp_path / "still.png"
    assert main(["animate", str(tmp_path / "run"), "--out", str(still), "--time", "0.5"]) == 0
    with Image.open(still) as image:
        assert image.size == (640, 480)
    assert main(["animate", str(tmp_path / "run"), "--out", str(tmp_path / "run.avi")]) == 2
    assert "expected a file ending in .gif, .mp4, .png" in capsys.readouterr().err
