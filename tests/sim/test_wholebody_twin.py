"""The whole-body scenario on the standing twin: simulation.plant mujoco for a floating tree."""

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pyclik.cli import main
from pyclik.config import build_tree_simulation
from pyclik.errors import ConfigError
from pyclik.paper.wholebody import SCENARIO
from pyclik.sim.mujoco_tree import FloatingTreePlant, FootContact
from pyclik.sim.twin import simulate_stack_physics
from pyclik.sim.verdict import Verdict

SOLES = ("left_sole_link", "right_sole_link")


@pytest.fixture(scope="module")
def scenario() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(SCENARIO.read_text())
    return data


def on_twin(scenario: dict[str, Any], seconds: float, **simulation: Any) -> dict[str, Any]:
    """The shipped scenario on its twin for ``seconds``."""
    data = copy.deepcopy(scenario)
    data["simulation"].update(plant="mujoco", time=seconds, **simulation)
    return data


def leaning(scenario: dict[str, Any]) -> dict[str, Any]:
    """The right hand pulled far forward and down, the polygon kept only to its edges by
    one period's rows (not the damper: they let the CoM run at the edge at full speed)."""
    data = on_twin(scenario, 1.0)
    data["limits"]["support_polygon"].update(margin=0.0, gain=None)
    hand = data["tasks"][0][0]
    del hand["trajectory"]
    hand.update(target={"position": [0.9, -0.4, 0.5], "rpy": [0, 1.2, 0]}, gains=1.0)
    return data


def refused(data: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as caught:
        build_tree_simulation(data, "wb.yaml")
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_the_twin_of_the_file_stands_on_the_polygon_s_soles(scenario: dict[str, Any]) -> None:
    setup = build_tree_simulation(on_twin(scenario, 1.0), "wb.yaml")
    plant = setup.plant
    assert isinstance(plant, FloatingTreePlant)
    assert plant.feet == tuple(FootContact(sole, 0.21, 0.13) for sole in SOLES)
    tree = setup.judged_tree
    # The URDF's effort limits, the standing servos' own being none.
    assert plant.torque_limits[tree.joint_index("leg_left_4_joint")] == 300.0
    assert plant.servo.velocity_bandwidth == 25.0


def test_the_first_second_of_the_scenario_stands_on_the_twin(scenario: dict[str, Any]) -> None:
    setup = build_tree_simulation(on_twin(scenario, 1.0), "wb.yaml")
    assert isinstance(setup.plant, FloatingTreePlant)
    run = simulate_stack_physics(
        setup.stack,
        setup.plant,
        setup.q0,
        solver=setup.solver,
        rate_hz=setup.rate_hz,
        duration=setup.time,
        engine=setup.engine,
        judge_by=setup.judged_tree,
    )
    stance = run.stance
    assert stance is not None
    assert stance.stood, stance.reasons()
    assert stance.reasons() == ()
    # Measured: 90 mm, both feet 424 N or more, the soles within 0.23 mm and 0.3 mrad.
    assert stance.smallest_margin > 0.05
    assert np.min(stance.normal_forces) > 0.25 * stance.weight
    settled = stance.time >= 0.5
    assert stance.carried[settled].mean() == pytest.approx(stance.weight, rel=0.03)
    assert np.max(stance.position_drift) < 1e-3
    assert stance.base_drop < 0.005
    # Neither foot's centre of pressure came near its sole's edge once the soles lay flat.
    assert stance.tipping == {}


def test_the_whole_scenario_stands_on_the_twin(scenario: dict[str, Any]) -> None:
    """The shipped file's ten seconds: the right hand on the ellipse, the robot standing."""
    setup = build_tree_simulation(on_twin(scenario, 10.0), "wb.yaml")
    assert isinstance(setup.plant, FloatingTreePlant)
    run = simulate_stack_physics(
        setup.stack,
        setup.plant,
        setup.q0,
        solver=setup.solver,
        rate_hz=setup.rate_hz,
        duration=setup.time,
        engine=setup.engine,
        judge_by=setup.judged_tree,
    )
    stance = run.stance
    assert stance is not None
    assert stance.stood, stance.reasons()
    # Measured: the CoM 18 mm inside the soles at its nearest, each foot 370 to 518 N,
    # no centre of pressure near its sole's edge, the hand 7.5 mm off the ellipse at most.
    assert stance.smallest_margin > 0.01
    assert np.min(stance.normal_forces) > 0.3 * stance.weight
    assert stance.tipping == {}
    assert stance.contact_lost == {}
    assert np.max(stance.position_drift) < 1e-3
    assert np.max(run.run.error("right hand", "position")) < 0.015


def test_a_lean_past_the_soles_falls_and_the_verdict_says_when(
    scenario: dict[str, Any], tmp_path: Path, capsys: Any
) -> None:
    config = tmp_path / "lean.yaml"
    config.write_text(yaml.safe_dump(leaning(scenario)))
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(config), "--out", str(out)]) == 1
    metrics = json.loads((out / "metrics.json").read_text())
    stance = metrics["stance"]
    assert not stance["stood"]
    assert set(stance["contact_lost_s"]) == set(SOLES)
    # The CoM leaves the soles first, then each foot lifts, then the base drops.
    left_at = stance["com_left_polygon_at_s"]
    assert left_at is not None
    assert stance["fell_at_s"] is not None
    assert left_at < min(stance["contact_lost_s"].values()) < stance["fell_at_s"] < 1.0
    # A foot tips about its sole's edge before the first one lifts.
    tipping = stance["tipping_at_s"]
    assert tipping
    assert min(tipping.values()) < min(stance["contact_lost_s"].values())
    assert metrics["verdict"]["verdict"] != Verdict.TRACKED
    assert set(stance["reasons"]) <= set(metrics["verdict"]["reasons"])
    printed = capsys.readouterr().out
    assert "stance           did NOT stand" in printed
    assert f"left the support polygon at t = {left_at:.3f} s" in printed


def test_a_contact_without_a_sole_size_is_refused_on_the_twin(scenario: dict[str, Any]) -> None:
    data = on_twin(scenario, 0.3)
    data["limits"]["support_polygon"] = {"feet": {"left_sole_link": [0.21, 0.13]}}
    message = refused(data)
    assert message.startswith("wb.yaml: constraints[1].frame: the twin needs the size of the sole")
    assert "'right_sole_link'" in message


def test_a_point_contact_is_refused_on_the_twin(scenario: dict[str, Any]) -> None:
    data = on_twin(scenario, 0.3)
    data["constraints"][1] = {**data["constraints"][1], "contact": "point", "gain": 50}
    message = refused(data)
    assert message.startswith("wb.yaml: constraints[1].contact: the twin stands a flat sole")


def test_a_loaded_model_is_refused_for_a_standing_tree(
    scenario: dict[str, Any], tmp_path: Path
) -> None:
    model = tmp_path / "talos.xml"
    model.write_text("<mujoco/>")
    data = on_twin(scenario, 0.3, physics={"mjcf": str(model)})
    assert refused(data).startswith("wb.yaml: simulation.physics.mjcf: a standing tree's twin")


def test_the_file_s_physics_keys_reach_the_standing_twin(scenario: dict[str, Any]) -> None:
    physics = {"velocity_bandwidth": 20, "torque_limit": 150, "rate_hz": 2000}
    setup = build_tree_simulation(on_twin(scenario, 0.3, physics=physics, bandwidth=20), "wb")
    plant = setup.plant
    assert isinstance(plant, FloatingTreePlant)
    assert (plant.servo.bandwidth, plant.servo.velocity_bandwidth) == (20.0, 20.0)
    assert plant.physics_rate_hz == 2000.0
    tree = setup.judged_tree
    # The smaller of the file's and the URDF's: the knee's 300, the wrist's 3.
    assert plant.torque_limits[tree.joint_index("leg_left_4_joint")] == 150.0
    assert plant.torque_limits[tree.joint_index("arm_right_5_joint")] == 3.0


def test_pyclik_twin_gives_the_whole_body_rows_with_their_stance(
    scenario: dict[str, Any], tmp_path: Path, capsys: Any
) -> None:
    config = tmp_path / "wb.yaml"
    data = copy.deepcopy(scenario)
    data["simulation"]["time"] = 0.5
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "twin"
    # The grippers sit on their upper limit 0 at half-sitting and sag past it (~1 µm) on
    # the twin: its rows are degraded, exit 1.
    assert main(["twin", "--config", str(config), "--out", str(out)]) == 1
    runs = json.loads((out / "twin.json").read_text())["runs"]
    assert [run["label"] for run in runs] == ["ideal plant", "twin", "twin inside the margin"]
    assert "stance" not in runs[0]
    for run in runs[1:]:
        assert run["stance"]["stood"]
        assert run["stance"]["smallest_com_margin_m"] > 0.05
    assert "twin: the robot stood: CoM margin down to" in (out / "twin.md").read_text()
    assert "    stance: stood: CoM margin down to" in capsys.readouterr().out
