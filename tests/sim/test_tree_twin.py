"""The physics twin of a tree's simulation file: config, simulate_stack, verdict, margin, CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from helpers import TALOS_URDF, limited_arm
from pyclik.cli import main
from pyclik.config import build_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import read_yaml
from pyclik.paper.humanoid import humanoid_tree
from pyclik.robot.tree import KinematicTree
from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant
from pyclik.sim.stack_run import StackLayout
from pyclik.sim.twin import MARGIN_HEADROOM, simulate_stack_physics
from pyclik.sim.verdict import Verdict

BOX_FILE = Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml"


def box_file(**simulation: Any) -> dict[str, Any]:
    """The paper's dual-arm box file, its simulation section updated."""
    data = read_yaml(BOX_FILE)
    assert isinstance(data, dict)
    return {**data, "simulation": {**data["simulation"], **simulation}}


def test_plant_mujoco_in_a_tree_file_is_the_trees_twin_behind_its_servos() -> None:
    setup = build_tree_simulation(
        box_file(plant="mujoco", bandwidth=25, physics={"torque_limit": 30, "rate_hz": 2000})
    )
    plant = setup.plant
    assert isinstance(plant, MujocoPlant)
    assert plant.robot.joint_names == setup.stack.tree.joint_names
    assert plant.servo == CascadedServo(bandwidth=25.0, torque_limit=30.0)
    assert plant.timestep == pytest.approx(5e-4)


@pytest.mark.parametrize(
    ("simulation", "key", "words"),
    [
        ({"plant": "mujoco", "physics": {"velocity_bandwith": 100}}, "physics", "unknown key"),
        ({"plant": "mujoco", "physics": {"urdf": "a.urdf"}}, "physics.urdf", "single arm"),
        ({"plant": "mujoco", "physics": {"tool_site": "t"}}, "physics.tool_site", "single arm"),
        ({"plant": "mujoco", "physics": {"velocity_bandwidth": 900}}, "physics", "physics_rate"),
        ({"plant": "mujoco", "physics": {"torque_limit": [1, 2]}}, "physics.torque_limit", "14"),
        ({"plant": "mujoco", "physics": {"feedforward": "jerk"}}, "physics.feedforward", "none"),
        ({"plant": "servo", "physics": {"torque_limit": 10}}, "physics", "plant: mujoco"),
        ({"plant": "ideal", "bandwidth": 20}, "bandwidth", "servo or mujoco"),
    ],
)
def test_a_bad_physics_section_is_a_one_line_error(
    simulation: dict[str, Any], key: str, words: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        build_tree_simulation(box_file(**simulation), "box.yaml")
    message = str(caught.value)
    assert message.startswith(f"box.yaml: simulation.{key}")
    assert words in message
    assert "\n" not in message


def test_a_floating_base_tree_without_contacts_on_the_twin_is_a_one_line_error() -> None:
    data = {
        "robot": {"urdf": str(TALOS_URDF), "floating_base": True},
        "tasks": [[{"type": "posture", "gains": 1.0}]],
        "solver": {"kind": "dls"},
        "simulation": {"plant": "mujoco", "time": 0.1},
    }
    # On its twin a floating base stands on its contacts; without any it would just fall.
    match = r"simulation\.plant: mujoco: a floating base stands .* it would fall at once"
    with pytest.raises(ConfigError, match=match) as caught:
        build_tree_simulation(data, "talos.yaml")
    assert "\n" not in str(caught.value)


def test_the_dual_arm_box_on_the_twin_keeps_its_references_inside_and_judges_the_physics() -> None:
    setup = build_tree_simulation(box_file(plant="mujoco"))
    assert isinstance(setup.plant, MujocoPlant)
    twin = simulate_stack_physics(
        setup.stack, setup.plant, setup.q0, solver=setup.solver, judge_by=setup.judged_tree
    )
    run, physics, tree = twin.run, twin.physics, setup.stack.tree
    # The box at the reference keeps every commanded reference inside the limits ...
    assert np.all(run.series.references[:, 0] >= tree.lower[0] - 1e-12)
    assert np.all(run.series.references[:, 0] <= tree.upper[0] + 1e-12)
    # ... and the arm behind its servos passes θ1's lower limit at some physics step,
    # which the verdict names, with the samples past it.
    assert physics.lowest[0] < tree.lower[0] - 1e-5
    assert twin.verdict.verdict is Verdict.DEGRADED
    assert any("physics: joint 'joint1'" in reason for reason in twin.verdict.reasons)
    assert physics.limit_margin == pytest.approx(physics.lowest[0] - tree.lower[0])
    assert physics.suggested_limit_margin == pytest.approx(
        MARGIN_HEADROOM * (physics.reference_lowest[0] - physics.lowest[0])
    )
    # What the chain twin records: torques within their limits, velocities, per sample.
    assert twin.efforts.shape == twin.joint_velocities.shape == (run.samples, tree.joint_count)
    assert np.all(physics.peak_efforts <= physics.torque_limits)
    assert np.all(np.max(np.abs(twin.efforts), axis=0) <= physics.peak_efforts)
    assert np.max(np.abs(twin.joint_velocities)) > 0.1
    # The box and the grip are held as on the ideal plant, to a few millimetres.
    assert run.summary.error_max[0] < 0.01
    assert run.summary.error_max[2] < 1e-3


def test_limit_margin_auto_calibrates_on_the_twin_and_keeps_the_joints_inside() -> None:
    uncalibrated = build_tree_simulation(box_file(plant="mujoco", start="current"))
    assert isinstance(uncalibrated.plant, MujocoPlant)
    measured = simulate_stack_physics(
        uncalibrated.stack, uncalibrated.plant, uncalibrated.q0, judge_by=uncalibrated.judged
    )
    data = box_file(plant="mujoco", start="current")
    data["robot"]["limit_margin"] = "auto"
    setup = build_tree_simulation(data)
    assert setup.calibrated
    assert setup.limit_margin == pytest.approx(measured.physics.suggested_limit_margin)
    assert setup.stack.tree.lower[0] == pytest.approx(setup.limit_margin)
    assert setup.judged_tree.lower[0] == 0.0
    assert isinstance(setup.plant, MujocoPlant)
    run = simulate_stack_physics(setup.stack, setup.plant, setup.q0, judge_by=setup.judged_tree)
    assert run.physics.limit_margin > 0.0
    assert run.verdict.verdict is Verdict.TRACKED


def test_limit_margin_auto_needs_the_twin() -> None:
    data = box_file()
    data["robot"]["limit_margin"] = "auto"
    with pytest.raises(ConfigError, match=r"robot\.limit_margin: auto calibrates"):
        build_tree_simulation(data, "box.yaml")


def test_a_run_is_judged_by_a_tree_of_its_own_joints_only() -> None:
    setup = build_tree_simulation(box_file())
    other = humanoid_tree().with_frame("box", "right_tool", np.eye(4))
    assert StackLayout.of(setup.stack, "sns", other).judged is other
    one_arm = KinematicTree.from_chains([limited_arm("right")])
    with pytest.raises(InvalidInputError, match="judge_by: expected the joints"):
        StackLayout.of(setup.stack, "sns", one_arm)


def test_simulate_and_twin_run_a_tree_file_on_the_twin(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["simulate", "--config", str(BOX_FILE), "--plant", "mujoco"]
    # Degraded, by the physics: exit 1, and the files are written.
    assert main([*argv, "--out", str(tmp_path / "sim")]) == 1
    record = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert record["verdict"]["verdict"] == "degraded"
    assert record["physics"]["lowest_positions_rad"][0] < 0.0
    assert record["physics"]["suggested_limit_margin_rad"] > 0.0
    assert "suggested limit_margin" in capsys.readouterr().out
    twin = ["twin", "--config", str(BOX_FILE), "--start", "current", "--out"]
    assert main([*twin, str(tmp_path / "twin")]) == 0
    runs = json.loads((tmp_path / "twin" / "twin.json").read_text())["runs"]
    assert [run["label"] for run in runs] == ["ideal plant", "twin", "twin inside the margin"]
    assert runs[2]["limit_margin_rad"] == runs[1]["physics"]["suggested_limit_margin_rad"]
    assert runs[2]["physics"]["lowest_positions_rad"][0] > 0.0
    assert runs[2]["verdict"]["verdict"] == "tracked"
    assert "twin inside the margin" in (tmp_path / "twin" / "twin.md").read_text()
    calibrated = [*argv, "--limit-margin", "auto", "--start", "current", "--out"]
    assert main([*calibrated, str(tmp_path / "auto")]) == 0
    record = json.loads((tmp_path / "auto" / "metrics.json").read_text())
    assert record["limit_margin"] == {"rad": runs[2]["limit_margin_rad"], "calibrated": True}
    assert record["verdict"]["verdict"] == "tracked"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["twin", "--start", "current"], "--start: has no effect without --config"),
        (["twin", "--config", "arm.yaml"], "arm.yaml: expected a file of tasks"),
        (["twin", "--config", "delayed.yaml"], "simulation.delay_steps: the twin's runs"),
        (["twin", "--config", "delayed.yaml", "--urdf", "a.urdf"], "--urdf: has no effect"),
    ],
)
def test_bad_twin_arguments_are_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "arm.yaml").write_text("simulation: {plant: mujoco}\n")
    (tmp_path / "delayed.yaml").write_text(json.dumps(box_file(plant="servo", delay_steps=2)))
    files = [str(tmp_path / word) if word.endswith(".yaml") else word for word in argv]
    assert main([*files, "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert message in error
    assert error.count("\n") == 1
    assert not (tmp_path / "out").exists()
