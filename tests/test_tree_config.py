"""Simulation files of tasks on a tree: the shipped dual-arm file, the errors, the CLI."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from helpers import G1_URDF, TALOS_URDF, talos_without_inertials
from pyclik.cli import main
from pyclik.config import build_tree_simulation, load_tree_simulation
from pyclik.errors import ConfigError
from pyclik.geometry.rotations import so3_log
from pyclik.paper.dual_arm import carry_box
from pyclik.sim.plants import DelayedPlant
from pyclik.sim.stack_run import simulate_stack
from pyclik.tasks import FrameTask, RelativeFrameTask

SHIPPED = Path(__file__).parent.parent / "src" / "pyclik" / "data" / "dual_arm_box.yaml"


def shipped() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(SHIPPED.read_text())
    return data


def test_the_shipped_file_is_the_papers_dual_arm_task() -> None:
    setup = load_tree_simulation(SHIPPED)
    box, grip = setup.stack.tasks
    assert isinstance(box, FrameTask)
    assert isinstance(grip, RelativeFrameTask)
    run = simulate_stack(
        setup.stack, setup.q0, solver=setup.solver, plant=setup.plant, rate_hz=setup.rate_hz
    )
    np.testing.assert_array_equal(run.series.velocities, carry_box().run.series.velocities)


def test_a_file_of_tasks_takes_levels_limits_and_a_delayed_servo() -> None:
    data = shipped()
    data["tasks"].append({"type": "posture", "gains": 0.1})
    data["limits"] = {"box": {"acceleration_limit": 5}}
    data["simulation"] = {"plant": "servo", "bandwidth": 20, "delay_steps": 2, "time": 1.5}
    setup = build_tree_simulation(data, "file.yaml")
    assert [len(level) for level in setup.stack.levels] == [2, 1]
    assert isinstance(setup.plant, DelayedPlant)
    assert setup.time == 1.5


@pytest.mark.parametrize(
    ("task", "message"),
    [
        (
            {"type": "frame", "frame": "nose"},
            "tasks[0][0].frame: task 'nose pose': frame: humanoid_upper_body: unknown frame 'nose'",
        ),
        (
            {"type": "frame", "frame": "hand", "trajectory": {"path": "line"}},
            "tasks[0][0].trajectory: task 'hand pose': frame: humanoid_upper_body: unknown "
            "frame 'hand'",
        ),
        (
            {"type": "relative_frame", "frame_a": "joint7", "frame_b": "right_tool"},
            "tasks[0][0].frame_b: task 'right_tool in joint7 pose': no joint connects frames "
            "'joint7' and 'right_tool'",
        ),
        (
            {"type": "frame", "frame": "right_tool", "rows": "position", "gains": "kp2"},
            "tasks[0][0].gains: expected kp2 on a task of 6 rows (pose), not 3",
        ),
        ({"type": "joint", "joints": ["elbow"]}, "unknown joint 'elbow'"),
        ({"type": "frame", "frame": "right_tool", "colour": 1}, "unknown key(s) colour"),
    ],
)
def test_a_bad_task_is_one_line_naming_its_key(task: dict[str, Any], message: str) -> None:
    data = {"tasks": [[task]], "simulation": {"time": 1.0}}
    with pytest.raises(ConfigError) as error:
        build_tree_simulation(data, "file.yaml")
    text = str(error.value)
    assert text.startswith("file.yaml: ")
    assert message in text
    assert "\n" not in text


def test_the_solver_takes_curvature_compensation_on_by_default_for_the_hard_ones() -> None:
    data = shipped()
    assert build_tree_simulation(data, "file.yaml").stack.curvature_compensation is None
    data["solver"] = {"kind": "sns", "curvature_compensation": False}
    assert build_tree_simulation(data, "file.yaml").stack.curvature_compensation is False


@pytest.mark.parametrize(
    ("solver", "message"),
    [
        (
            {"kind": "sns", "curvature_compensation": "yes"},
            "file.yaml: solver.curvature_compensation: expected true, false or null, got 'yes'",
        ),
        (
            {"kind": "dls", "curvature_compensation": True},
            "file.yaml: solver.curvature_compensation: only the hard solvers (sns, qp) take "
            "it; dls keeps",
        ),
    ],
)
def test_a_bad_curvature_compensation_is_one_line_naming_its_key(
    solver: dict[str, Any], message: str
) -> None:
    data = shipped()
    data["solver"] = solver
    with pytest.raises(ConfigError) as error:
        build_tree_simulation(data, "file.yaml")
    assert str(error.value).startswith(message)


def test_a_level_with_more_rows_than_its_joints_is_refused() -> None:
    data = {
        "tasks": [[{"type": "frame", "frame": "right_tool"}, {"type": "frame", "frame": "joint6"}]],
        "simulation": {"time": 1.0},
    }
    with pytest.raises(ConfigError, match=r"file.yaml: tasks: level 0 .*12 equality rows, but "):
        build_tree_simulation(data, "file.yaml")


def test_pyclik_simulate_runs_the_shipped_file(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(SHIPPED), "--out", str(out)]) == 0
    assert {path.name for path in out.iterdir()} == {"metrics.json", "run.png", "timeseries.csv"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["verdict"]["verdict"] == "tracked"
    assert metrics["tasks"]["grip"]["position_error_max_m"] < 1e-4
    assert metrics["tasks"]["grip"]["angle_error_max_rad"] < 1e-3
    assert metrics["limit_violation_samples"] == 0
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 1001
    assert "Verdict: tracked" in capsys.readouterr().out


def test_pyclik_simulate_refuses_a_single_arm_flag_on_a_file_of_tasks(
    tmp_path: Path, capsys: Any
) -> None:
    argv = ["simulate", "--config", str(SHIPPED), "--out", str(tmp_path / "x"), "--arm", "left"]
    assert main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("pyclik: error: --arm: has no effect on a file of tasks")
    assert "\n" not in error


def test_pyclik_simulate_takes_the_rate_and_time_flags(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["simulate", "--config", str(SHIPPED), "--out", str(out), "--time", "0.5"]
    assert main([*argv, "--rate", "200"]) == 0
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1 + 101


def floating_robot(tmp_path: Path, urdf: str, tasks: list[Any], solver: str = "sns") -> Path:
    """A file of ``tasks`` on the URDF document ``urdf`` on a floating base, 0.5 s."""
    (tmp_path / "robot.urdf").write_text(urdf)
    data = {
        "robot": {"urdf": "robot.urdf", "floating_base": True},
        "tasks": tasks,
        "solver": {"kind": solver},
        "simulation": {"time": 0.5},
    }
    path = tmp_path / "talos.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def hand_and_posture(hand: str) -> list[Any]:
    """A level of the hand's pose along Table II's ellipse at it, then a posture."""
    return [
        {"type": "frame", "frame": hand, "gains": "kp2", "trajectory": {}},
        {"type": "posture", "gains": 0.1},
    ]


@pytest.mark.parametrize("mass", [None, "0"], ids=["no inertial", "zero masses"])
def test_a_com_task_on_a_floating_base_without_masses_is_one_line(
    tmp_path: Path, capsys: Any, mass: str | None
) -> None:
    path = floating_robot(tmp_path, talos_without_inertials(mass=mass), [{"type": "com"}])
    with pytest.raises(ConfigError) as error:
        load_tree_simulation(path)
    assert str(error.value) == (
        f"{path}: tasks[0].type: task 'centre of mass': tree 'talos': a floating base needs "
        "the bodies' inertias for the centre of mass; its total mass is 0 kg (no <inertial> "
        "with a mass in its URDF)"
    )
    assert main(["simulate", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message
    assert "a floating base needs the bodies' inertias" in message


def test_a_floating_base_without_inertials_still_runs_tasks_of_frames(tmp_path: Path) -> None:
    tasks = hand_and_posture("gripper_right_base_link")
    path = floating_robot(tmp_path, talos_without_inertials(), tasks)
    assert main(["simulate", "--config", str(path), "--out", str(tmp_path / "run")]) == 0


def test_a_com_task_on_a_floating_base_with_a_massless_root_link_runs(tmp_path: Path) -> None:
    tasks = [[{"type": "com", "gains": 5.0}], [{"type": "posture", "gains": 0.1}]]
    path = floating_robot(tmp_path, talos_without_inertials("base_link"), tasks)
    assert main(["simulate", "--config", str(path), "--out", str(tmp_path / "run")]) == 0


@pytest.mark.parametrize("solver", ["sns", "qp"])
@pytest.mark.parametrize(
    ("urdf", "hand"),
    [(TALOS_URDF, "gripper_right_base_link"), (G1_URDF, "right_rubber_hand")],
    ids=["Talos", "G1"],
)
def test_a_hand_task_on_a_floating_humanoid_runs_end_to_end(
    tmp_path: Path, urdf: Path, hand: str, solver: str
) -> None:
    # No contacts hold the robot: the base carries the hand along its ellipse.
    path = floating_robot(tmp_path, urdf.read_text(), hand_and_posture(hand), solver)
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(path), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["verdict"]["verdict"] == "tracked"
    assert metrics["limit_violation_samples"] == 0
    with (out / "timeseries.csv").open() as stream:
        header = stream.readline().strip().split(",")
    table = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert table.shape == (51, len(header))
    assert np.all(np.isfinite(table))
    columns = {name: table[:, k] for k, name in enumerate(header)}
    base = np.column_stack([columns[f"base_{a}"] for a in ("x_m", "y_m", "z_m")])
    quaternion = np.column_stack([columns[f"base_q{a}"] for a in "xyzw"])
    np.testing.assert_allclose(np.linalg.norm(quaternion, axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(base[-1] - base[0]) > 1e-3
    # The hand's recorded pose is the tree's at the recorded q, base and joints.
    tree = load_tree_simulation(path).stack.tree
    first = header.index("base_x_m")
    q = table[-1, first : first + tree.n_q]
    pose = tree.frame_pose(q, hand)
    actual = [columns[f"{hand} pose actual_{a}_m"][-1] for a in "xyz"]
    np.testing.assert_allclose(actual, pose[:3, 3], atol=1e-12)
    turn = [columns[f"{hand} pose actual_rotvec_{a}_rad"][-1] for a in "xyz"]
    np.testing.assert_allclose(turn, so3_log(pose[:3, :3]), atol=1e-12)
