from pathlib import Path

import numpy as np
import pytest

from helpers import PANDA_URDF
from pyclik.cli import main
from pyclik.control.controller import ClikController
from pyclik.errors import ConfigError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics, joint_frames
from pyclik.sim.simulation import simulate
from pyclik.view.scene import (
    AT,
    FREE,
    NEAR,
    ArmTrack,
    frame_rate_stride,
    limit_states,
    load_meshes,
    load_tracks,
    skeleton,
    visual_poses,
)


def test_skeleton_runs_through_base_joint_origins_and_tool() -> None:
    arm = humanoid_arm("left")
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, arm.dof)
        points = skeleton(arm, q)
        assert points.shape == (arm.dof + 2, 3)
        np.testing.assert_array_equal(points[0], 0.0)
        np.testing.assert_allclose(points[1:-1], joint_frames(arm, q)[:, :3, 3], atol=1e-12)
        np.testing.assert_allclose(points[-1], forward_kinematics(arm, q).position, atol=1e-12)


def test_limit_states_mark_near_at_and_past_a_limit() -> None:
    lower = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -np.inf])
    upper = np.array([1.0, 1.0, 1.0, 1.0, 1.0, np.inf])
    q = np.array([0.5, 0.95, 0.05, 1.0, 1.3, 1e6])
    assert limit_states(lower, upper, q).tolist() == [FREE, NEAR, NEAR, AT, AT, FREE]
    # Rows of a run at once.
    assert limit_states(lower, upper, np.stack([q, q])).shape == (2, 6)


def test_a_track_needs_the_runs_joints() -> None:
    right, left = humanoid_arm("right"), humanoid_arm("left")
    run = simulate(ClikController(right), ellipse_trajectory(0.2), label="right")
    track = ArmTrack.from_run(right, run)
    assert track.points.shape == (run.time.size, 9, 3)
    np.testing.assert_allclose(track.points[:, -1], run.actual_positions, atol=1e-12)
    assert track.index(0.1) == 10
    assert track.index(-1.0) == 0
    assert track.index(99.0) == run.time.size - 1
    with pytest.raises(ConfigError, match="expected the joints of humanoid_left_arm"):
        ArmTrack.from_run(left, run)


def test_tracks_find_their_arm_and_limits(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = [
        "simulate",
        "--out",
        str(out),
        "--duration",
        "0.5",
        "--limit",
        "joint1=0:0.05",
        "--keep-going",
    ]
    assert main(argv) == 0
    # The folder's metrics.json gives the run's own arm, θ1's limit included.
    (from_folder,) = load_tracks([out])
    assert isinstance(from_folder, ArmTrack)
    assert from_folder.chain.upper[0] == 0.05
    # A CSV elsewhere gets the shipped model's arm of the same joints (its own limits).
    alone = tmp_path / "alone.csv"
    alone.write_text((out / "timeseries.csv").read_text())
    (from_file,) = load_tracks([alone])
    assert isinstance(from_file, ArmTrack)
    assert from_file.chain.joint_names == from_folder.chain.joint_names
    assert from_file.chain.upper[0] == 2.9
    np.testing.assert_allclose(from_file.points, from_folder.points, atol=1e-12)
    renamed = tmp_path / "renamed.csv"
    renamed.write_text(alone.read_text().replace("joint1_", "shoulder_"))
    with pytest.raises(ConfigError, match="--model"):
        load_tracks([renamed])
    with pytest.raises(ConfigError, match="no such file"):
        load_tracks([tmp_path / "missing"])


def test_frame_stride_gives_the_asked_rate() -> None:
    time = np.arange(1001) / 100.0
    assert frame_rate_stride(time, 20.0) == 5
    assert frame_rate_stride(time, 500.0) == 1
    assert frame_rate_stride(time[:1], 20.0) == 1
    # A rate so low that 1 / (fps · period) overflows: one frame, and the last.
    assert frame_rate_stride(time, 1e-320) == 1000
    assert frame_rate_stride(time, 5e-324) == 1000


def test_urdf_meshes_are_posed_where_the_urdf_puts_their_links() -> None:
    import yourdfpy

    chain = SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")
    assert [v.link for v in chain.visuals] == [f"panda_link{i}" for i in range(8)] + ["panda_hand"]
    # yourdfpy's own scene graph is the reference: the link frames it computes, times each
    # visual's origin in the URDF.
    reference = yourdfpy.URDF.load(str(PANDA_URDF), build_scene_graph=True, load_meshes=False)
    origins = {
        link.name: np.eye(4) if link.visuals[0].origin is None else link.visuals[0].origin
        for link in reference.robot.links
        if link.visuals
    }
    rng = np.random.default_rng(11)
    for q in chain.random_configurations(4, rng):
        reference.update_cfg(dict(zip(chain.joint_names, q, strict=True)))
        poses = visual_poses(chain, q)
        for visual, pose in zip(chain.visuals, poses, strict=True):
            expected = reference.get_transform(visual.link, "panda_link0") @ origins[visual.link]
            np.testing.assert_allclose(pose, expected, atol=1e-12)
    meshes = load_meshes(chain)
    assert meshes is not None
    assert [visual for visual, _ in meshes] == list(chain.visuals)
    assert all(len(mesh.faces) > 1000 for _, mesh in meshes)


def test_a_missing_mesh_warns_and_draws_the_arm_as_links(tmp_path: Path) -> None:
    # A copy of the Panda's URDF elsewhere, naming its meshes by absolute path, one of them
    # wrong.
    text = PANDA_URDF.read_text().replace("visual/link3.dae", "visual/link3_gone.dae")
    package = "package://example-robot-data/robots/panda_description/"
    path = tmp_path / "panda.urdf"
    path.write_text(text.replace(package, f"{PANDA_URDF.parents[1]}/"))
    chain = SerialChain.from_urdf(path, base="panda_link0", tip="panda_hand")
    assert [v.link for v in chain.visuals if not v.found] == ["panda_link3"]
    with pytest.warns(UserWarning, match=r"link3_gone.dae of link 'panda_link3' \(no such file\)"):
        assert load_meshes(chain) is None
    assert load_meshes(humanoid_arm("right")) is None
