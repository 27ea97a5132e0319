"""Whole-body simulation files: contacts, the support polygon, a standing start, their errors."""

import copy
import importlib.metadata
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pyclik.cli import main
from pyclik.config import build_tree_simulation, load_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import package_file
from pyclik.limits import JointBox, SupportPolygon
from pyclik.robot.tree import KinematicTree
from pyclik.sim.stack_batch import simulate_stack_batch
from pyclik.sim.stack_run import simulate_stack
from pyclik.stack import Stack
from pyclik.tasks import ContactTask, PostureTask

SHIPPED = Path(__file__).parent.parent / "src" / "pyclik" / "data" / "talos_wholebody.yaml"
SOLES = ("left_sole_link", "right_sole_link")


@pytest.fixture(scope="module")
def scenario() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(SHIPPED.read_text())
    return data


def edited(scenario: dict[str, Any], **sections: Any) -> dict[str, Any]:
    """The shipped scenario with ``sections`` replaced, simulated for a short time."""
    data = copy.deepcopy(scenario)
    data.update(sections)
    data["simulation"] = {**data["simulation"], "time": 0.3, **sections.get("simulation", {})}
    return data


def refused(data: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as caught:
        build_tree_simulation(data, "wb.yaml")
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_the_shipped_file_stands_talos_on_both_soles() -> None:
    setup = load_tree_simulation(SHIPPED)
    stack, tree = setup.stack, setup.stack.tree
    assert (tree.n_v, tree.floating_base) == (38, True)
    assert [task.frame for task in stack.constraints if isinstance(task, ContactTask)] == list(
        SOLES
    )
    assert [type(limit) for limit in stack.limits] == [JointBox, SupportPolygon]
    for sole in SOLES:  # half-sitting, the soles levelled flat on the ground
        pose = tree.frame_pose(setup.q0, sole)
        assert abs(pose[2, 3]) < 1e-9
        np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, 1.0], rtol=0.0, atol=1e-12)
    offset = tree.n_q - tree.joint_count
    # Levelling the soles moves the legs by about their 1.7 mrad tilt, the knee much less.
    knee = setup.q0[offset + tree.joint_index("leg_left_4_joint")]
    assert knee == pytest.approx(0.859395, abs=1e-5)
    assert (setup.engine, setup.rate_hz, setup.time) == ("auto", 100.0, None)


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_a_short_run_of_the_file_holds_the_feet_and_the_balance(
    scenario: dict[str, Any], solver: str
) -> None:
    setup = build_tree_simulation(edited(scenario, solver={"kind": solver}), "wb.yaml")
    run = simulate_stack(
        setup.stack, setup.q0, solver=setup.solver, duration=setup.time, engine=setup.engine
    )
    for sole in SOLES:
        assert np.max(run.error(f"{sole} flat contact", "position")) < 1e-6
    polygon = setup.stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    tree = setup.stack.tree
    clearance = [polygon.clearance(tree.center_of_mass(q)[:2]) for q in run.series.positions]
    assert min(clearance) >= 0.0
    assert run.summary.limit_violation_samples == 0


def test_a_contact_frame_not_on_the_robot_is_named(scenario: dict[str, Any]) -> None:
    contacts = [{"type": "contact", "frame": "left_hoof"}]
    message = refused(edited(scenario, constraints=contacts))
    assert "wb.yaml: constraints[0].frame:" in message
    assert "unknown frame 'left_hoof'" in message


def test_contacts_that_over_constrain_the_robot_are_refused(scenario: dict[str, Any]) -> None:
    sole = {"type": "contact", "frame": "left_sole_link"}
    message = refused(edited(scenario, constraints=[sole, {**sole, "name": "again"}]))
    assert message.startswith("wb.yaml: simulation.q0: constraints (")
    assert "12 equality rows of rank 6 at the start: they over-constrain the robot" in message


def test_a_polygon_of_two_points_is_refused(scenario: dict[str, Any]) -> None:
    polygon = {"points": [[0, 0], [0.1, 0]], "margin": 0.0}
    message = refused(edited(scenario, limits={"support_polygon": polygon}))
    assert message.startswith("wb.yaml: limits.support_polygon.points: support polygon:")
    assert "expected at least three points" in message


def test_a_polygon_without_the_centre_of_mass_at_the_start_is_refused(
    scenario: dict[str, Any],
) -> None:
    polygon = {"points": [[1, 1], [1.2, 1], [1, 1.2]]}
    message = refused(edited(scenario, limits={"support_polygon": polygon}))
    assert message.startswith("wb.yaml: simulation.q0: support polygon: the centre of mass")
    assert "outside the support polygon" in message


def test_a_polygon_needs_feet_or_points(scenario: dict[str, Any]) -> None:
    message = refused(edited(scenario, limits={"support_polygon": {"margin": 0.02}}))
    assert message.startswith("wb.yaml: limits.support_polygon: expected feet")


def test_a_floating_base_without_inertias_is_refused(
    scenario: dict[str, Any], tmp_path: Path
) -> None:
    (tmp_path / "bare.urdf").write_text(
        '<robot name="bare"><link name="base"/><link name="foot"/>'
        '<joint name="ankle" type="revolute"><parent link="base"/><child link="foot"/>'
        '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        "</robot>"
    )
    data = {
        "robot": {"urdf": "bare.urdf", "floating_base": True},
        "constraints": [{"type": "contact", "frame": "foot"}],
        "tasks": [{"type": "posture"}],
        "simulation": {"time": 1},
    }
    with pytest.raises(ConfigError) as caught:
        build_tree_simulation(data, str(tmp_path / "wb.yaml"))
    assert str(caught.value).startswith(f"{tmp_path / 'wb.yaml'}: robot.floating_base: bare has")
    assert "no <inertial>" in str(caught.value)


def test_an_unknown_reference_posture_names_the_srdf(scenario: dict[str, Any]) -> None:
    simulation = copy.deepcopy(scenario["simulation"])
    simulation["q0"]["reference"] = "crouching"
    message = refused(edited(scenario, simulation=simulation))
    assert message.startswith("wb.yaml: simulation.q0.srdf: ")
    assert message.endswith("talos.srdf: no <group_state name='crouching'> (states: half_sitting)")


def test_a_robot_package_file_names_what_is_missing(
    scenario: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = {"urdf": {"package": "example-robot-data", "path": "talos_data/robots/nope.urdf"}}
    message = refused(edited(scenario, robot=robot))
    assert message.startswith("wb.yaml: robot.urdf.package: package 'example-robot-data' has no")
    robot = {"urdf": {"package": "robots-of-mine", "path": "a.urdf"}}
    assert "expected a package among example-robot-data" in refused(edited(scenario, robot=robot))

    def not_installed(name: str) -> importlib.metadata.Distribution:
        raise importlib.metadata.PackageNotFoundError(name)

    # The wheel cannot be uninstalled under the test: its lookup reports it missing instead.
    monkeypatch.setattr(importlib.metadata, "distribution", not_installed)
    with pytest.raises(InvalidInputError, match=r"pip install 'pyclik\[wholebody\]'"):
        package_file("example-robot-data", "talos_data/srdf/talos.srdf")


def test_every_runner_checks_the_start_before_its_first_step(
    talos_fixed: KinematicTree,
) -> None:
    q = talos_fixed.neutral()
    away = SupportPolygon([[1, 1], [1.2, 1], [1, 1.2]], name="far polygon")
    stack = Stack(talos_fixed, [PostureTask(talos_fixed, q)], limits=[away])
    for engine in ("numpy", "compiled"):
        with pytest.raises(InvalidInputError, match="far polygon: the centre of mass starts"):
            simulate_stack(stack, q, solver="qp", duration=0.1, engine=engine)
    with pytest.raises(InvalidInputError, match=r"^run0: far polygon: the centre of mass starts"):
        simulate_stack_batch([stack], solver="qp", duration=0.1)


@pytest.fixture(scope="module")
def talos_fixed(scenario: dict[str, Any]) -> KinematicTree:
    """Talos on a fixed base: a tree with masses that the compiled loop runs."""
    urdf = package_file("example-robot-data", scenario["robot"]["urdf"]["path"])
    return KinematicTree.from_urdf(urdf)


def test_pyclik_simulate_refuses_a_start_outside_the_polygon_in_one_line(
    scenario: dict[str, Any], tmp_path: Path, capsys: Any
) -> None:
    polygon = {"points": [[1, 1], [1.2, 1], [1, 1.2]]}
    config = tmp_path / "wb.yaml"
    config.write_text(yaml.safe_dump(edited(scenario, limits={"support_polygon": polygon})))
    assert main(["simulate", "--config", str(config), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"pyclik: error: {config}: simulation.q0: support polygon:")
    assert "\n" not in error
    assert not (tmp_path / "out").exists()


def test_pyclik_simulate_takes_the_engine(
    scenario: dict[str, Any], tmp_path: Path, capsys: Any
) -> None:
    config = tmp_path / "wb.yaml"
    config.write_text(yaml.safe_dump(edited(scenario)))
    argv = ["simulate", "--config", str(config), "--out", str(tmp_path / "out")]
    assert main([*argv, "--engine", "numpy"]) == 0
    assert "Verdict: tracked" in capsys.readouterr().out
    assert main([*argv, "--engine", "compiled"]) == 0
    assert "Verdict: tracked" in capsys.readouterr().out


def test_the_view_finds_a_robot_package_urdf(scenario: dict[str, Any]) -> None:
    from pyclik.view.tree_run import urdf_of

    urdf = urdf_of(scenario, str(SHIPPED))
    assert urdf == package_file("example-robot-data", "talos_data/robots/talos_reduced.urdf")


def test_the_engine_flag_is_refused_on_a_single_arm(tmp_path: Path, capsys: Any) -> None:
    assert main(["simulate", "--engine", "numpy", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert error == "pyclik: error: --engine: has no effect without a file of tasks (tasks:)"


def test_the_polygon_s_gain_is_its_velocity_damper(scenario: dict[str, Any]) -> None:
    limits = copy.deepcopy(scenario["limits"])
    limits["support_polygon"]["gain"] = 2.5
    setup = build_tree_simulation(edited(scenario, limits=limits), "wb.yaml")
    polygon = setup.stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    assert polygon.gain == 2.5
    assert polygon.rate(0.01) == 2.5
    limits["support_polygon"]["gain"] = None
    setup = build_tree_simulation(edited(scenario, limits=limits), "wb.yaml")
    polygon = setup.stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    assert polygon.gain is None


@pytest.mark.parametrize("gain", [0, -2, "fast", True])
def test_a_polygon_gain_that_is_not_a_rate_is_refused(scenario: dict[str, Any], gain: Any) -> None:
    limits = copy.deepcopy(scenario["limits"])
    limits["support_polygon"]["gain"] = gain
    message = refused(edited(scenario, limits=limits))
    assert message.startswith("wb.yaml: limits.support_polygon.gain: expected")


def test_a_levelled_standing_start_lays_the_soles_flat(scenario: dict[str, Any]) -> None:
    simulation = copy.deepcopy(scenario["simulation"])
    for level, tilt in ((True, 0.0), (False, 0.001708)):
        simulation["q0"]["level"] = level
        setup = build_tree_simulation(edited(scenario, simulation=simulation), "wb.yaml")
        for sole in SOLES:
            pose = setup.stack.tree.frame_pose(setup.q0, sole)
            assert np.arccos(min(pose[2, 2], 1.0)) == pytest.approx(tilt, abs=1e-6)
            assert abs(pose[2, 3]) < 1e-9


def test_a_q0_level_that_is_not_a_boolean_is_refused(scenario: dict[str, Any]) -> None:
    simulation = copy.deepcopy(scenario["simulation"])
    simulation["q0"]["level"] = "yes"
    message = refused(edited(scenario, simulation=simulation))
    assert message == "wb.yaml: simulation.q0.level: expected true or false, got 'yes'"
