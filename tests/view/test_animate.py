import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from helpers import PANDA_URDF
from pyclik.cli import main
from pyclik.control.controller import ClikController
from pyclik.errors import PyclikError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.simulation import simulate
from pyclik.typing import FloatArray
from pyclik.view.animate import (
    MESH_FACES,
    ffmpeg_executable,
    render_frames,
    simplify_mesh,
    write_animation,
)
from pyclik.view.scene import (
    AT,
    LIMIT_COLOURS,
    LINK_COLOUR,
    ArmTrack,
    limit_states,
    load_meshes,
    load_tracks,
    skeleton,
)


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
        assert image.info["duration"] == 200
        shown = [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(image)]
    # Each frame as the GIF shows it (its changed part over the frames before) is the frame
    # drawn, to its 63 colours.
    assert len(shown) == len(frames)
    for back, drawn in zip(shown, frames, strict=True):
        assert np.mean(np.max(np.abs(back - drawn), axis=2) > 60) < 1e-3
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


def test_an_animation_holds_one_frame_at_a_time(tmp_path: Path) -> None:
    import tracemalloc

    arm = humanoid_arm("right")
    long_run = ArmTrack.from_run(arm, simulate(ClikController(arm), ellipse_trajectory(20.0)))
    frame_bytes = 320 * 240 * 3
    tracemalloc.start()
    try:
        frames, rate = render_frames([("", [long_run])], fps=10.0, width=320, height=240)
        write_animation(frames, rate, tmp_path / "long.gif")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # The figure and one frame at a time take about 14 frames' worth (3 MB); held all at
    # once, the frames alone would take 201 × 230 kB = 46 MB.
    assert peak < 40 * frame_bytes
    with Image.open(tmp_path / "long.gif") as image:
        assert sum(1 for _ in ImageSequence.Iterator(image)) == 201


PANDA_Q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])


def still(chain: SerialChain, q: FloatArray) -> ArmTrack:
    """A track of ``chain`` standing at ``q`` [rad] for 0.1 s, its tool where it wants it."""
    positions = np.array([q, q])
    tool = forward_kinematics(chain, q)
    return ArmTrack(
        name=chain.name,
        chain=chain,
        time=np.array([0.0, 0.1]),
        joint_positions=positions,
        points=np.array([skeleton(chain, q)] * 2),
        states=limit_states(chain.lower, chain.upper, positions),
        desired_positions=np.array([tool.position] * 2),
        desired_rotations=np.array([tool.rotation] * 2),
        actual_positions=np.array([tool.position] * 2),
        actual_rotations=np.array([tool.rotation] * 2),
    )


@pytest.fixture(scope="module")
def panda() -> SerialChain:
    return SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")


def frame(track: ArmTrack) -> np.ndarray:
    frames, _ = render_frames([("", [track])], width=320, height=240, at=0.0)
    return frames[0].astype(int)


def near(image: np.ndarray, colour: object, tolerance: int = 40) -> np.ndarray:
    mask: np.ndarray = np.all(np.abs(image - np.asarray(colour, dtype=int)) < tolerance, axis=2)
    return mask


def test_a_urdf_arm_is_animated_with_its_meshes(panda: SerialChain) -> None:
    meshes = frame(still(panda, PANDA_Q))
    links = frame(still(dataclasses.replace(panda, visuals=()), PANDA_Q))
    arm = near(links, LINK_COLOUR)
    assert arm.sum() > 200
    # The meshes replace the links: where the links were, the meshes are drawn.
    assert near(meshes, LINK_COLOUR)[arm].mean() < 0.05
    changed = np.any(np.abs(meshes - links) > 30, axis=2)
    assert changed[arm].mean() > 0.8
    # And they are wider than the links, and shaded: many shades of the grey Panda.
    assert changed.sum() > 3 * arm.sum()
    greys = meshes[changed & near(meshes, (128, 128, 128), 100)]
    assert len(np.unique(greys[:, 0] // 8)) > 8


def test_a_joint_at_its_limit_shows_on_the_meshes(panda: SerialChain) -> None:
    at_limit = PANDA_Q.copy()
    at_limit[3] = panda.lower[3]
    red = LIMIT_COLOURS[AT]
    # The tool frames' x axes are red too; a joint at its limit adds a red disc.
    assert (
        near(frame(still(panda, at_limit)), red).sum()
        > near(frame(still(panda, PANDA_Q)), red).sum() + 30
    )


def test_a_missing_mesh_warns_and_animates_the_links(panda: SerialChain) -> None:
    gone = dataclasses.replace(panda.visuals[3], mesh="/nowhere/link3_gone.dae", found=False)
    broken = dataclasses.replace(panda, visuals=(*panda.visuals[:3], gone, *panda.visuals[4:]))
    with pytest.warns(UserWarning, match=r"link3_gone.dae of link 'panda_link3' \(no such file\)"):
        drawn = frame(still(broken, PANDA_Q))
    assert np.array_equal(drawn, frame(still(dataclasses.replace(panda, visuals=()), PANDA_Q)))


def test_without_trimesh_the_arm_is_animated_as_links(
    panda: SerialChain, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "trimesh", None)  # import trimesh raises ImportError
    with pytest.warns(UserWarning, match=r"without trimesh .*drawing the arm as links"):
        drawn = frame(still(panda, PANDA_Q))
    assert near(drawn, LINK_COLOUR).sum() > 200


def test_meshes_are_simplified_to_a_few_hundred_triangles_of_their_shape(
    panda: SerialChain,
) -> None:
    meshes = load_meshes(panda)
    assert meshes is not None
    for _, mesh in meshes:
        vertices, faces, labels = simplify_mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        assert MESH_FACES / 3 < len(faces) <= MESH_FACES
        assert labels.shape == (len(mesh.vertices),)
        assert faces.max() < len(vertices)
        # Each vertex moved to the mean of its cell, within a cell of where it was.
        moved = np.linalg.norm(vertices[labels] - mesh.vertices, axis=1)
        assert np.max(moved) < 0.3 * np.max(mesh.extents)
        np.testing.assert_allclose(
            vertices.min(axis=0), mesh.bounds[0], atol=0.15 * np.max(mesh.extents)
        )
        np.testing.assert_allclose(
            vertices.max(axis=0), mesh.bounds[1], atol=0.15 * np.max(mesh.extents)
        )
    small = np.array([[0, 1, 2]])
    same = simplify_mesh(np.eye(3), small)
    assert same[1] is small


def test_animate_a_urdf_run_finds_its_meshes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    argv = ["simulate", "--out", str(run), "--duration", "0.5", "--keep-going"]
    argv += ["--urdf", str(PANDA_URDF), "--base", "panda_link0", "--tip", "panda_hand"]
    assert main(argv) == 0
    model = tmp_path / "panda.yaml"
    model.write_text(
        f"urdf: {PANDA_URDF}\nchains:\n  panda: {{base: panda_link0, tip: panda_hand}}\n"
    )
    # The run's metrics.json names its URDF; so does a model file, for the CSV alone.
    stills = []
    for name, source in (("metrics", [str(run)]), ("model", [str(run / "timeseries.csv")])):
        out = tmp_path / f"{name}.png"
        extra = ["--model", str(model)] if name == "model" else []
        assert main(["animate", *source, *extra, "--out", str(out), "--time", "0.2"]) == 0
        with Image.open(out) as image:
            stills.append(np.asarray(image.convert("RGB")).astype(int))
    assert np.array_equal(stills[0], stills[1])
    (track,) = load_tracks([run])
    assert isinstance(track, ArmTrack)
    assert track.chain.visuals
    bare = dataclasses.replace(track, chain=dataclasses.replace(track.chain, visuals=()))
    links = render_frames([("", [bare])], at=0.2)[0][0].astype(int)
    # Drawn with meshes, not links.
    assert near(stills[0], LINK_COLOUR).sum() < 0.2 * near(links, LINK_COLOUR).sum()
    assert np.mean(np.any(np.abs(stills[0] - links) > 30, axis=2)) > 0.02
