"""The standing twin: Talos on MuJoCo with its base free and its feet on a floor."""

from collections.abc import Callable

import mujoco
import numpy as np
import pytest

from helpers import TALOS_URDF, random_tree
from pyclik.errors import InvalidInputError
from pyclik.robot.stance import place_on_ground, reference_configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.mujoco_tree import (
    FLOOR,
    TALOS_FEET,
    FloatingTreePlant,
    FootContact,
    foot_geom,
    tree_mjcf,
    urdf_effort_limits,
)
from pyclik.sim.twin import StanceReport, simulate_stack_physics, support_margin
from pyclik.sim.verdict import Verdict
from pyclik.stack.stack import Stack
from pyclik.tasks.posture import PostureTask
from pyclik.typing import FloatArray

TALOS_SRDF = TALOS_URDF.parents[1] / "srdf/talos.srdf"
SOLES = [foot.frame for foot in TALOS_FEET]
PERIOD = 0.01


@pytest.fixture(scope="module")
def talos() -> KinematicTree:
    return KinematicTree.from_urdf(TALOS_URDF, floating_base=True)


@pytest.fixture(scope="module")
def standing(talos: KinematicTree) -> FloatArray:
    return place_on_ground(talos, reference_configuration(talos, TALOS_SRDF), SOLES)


@pytest.fixture(scope="module")
def plant(talos: KinematicTree) -> FloatingTreePlant:
    return FloatingTreePlant(talos, TALOS_FEET, effort_limits=urdf_effort_limits(talos, TALOS_URDF))


def held(
    plant: FloatingTreePlant,
    start: FloatArray,
    reference: Callable[[float], FloatArray],
    time: float,
) -> StanceReport:
    """Run the twin from ``start`` under ``reference(t)`` for ``time`` [s]; its report."""
    plant.reset(start)
    for k in range(round(time / PERIOD)):
        plant.step(reference(k * PERIOD), PERIOD)
    return StanceReport.of(plant)


def test_the_floating_model_stands_the_tree_on_its_feet(talos: KinematicTree) -> None:
    model = mujoco.MjModel.from_xml_string(tree_mjcf(talos, contacts=TALOS_FEET))
    assert (model.nq, model.nv) == (talos.n_q, talos.n_v)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert mujoco.mj_getTotalmass(model) == pytest.approx(talos.total_mass, rel=1e-12)
    colliding = {
        model.geom(g).name
        for g in range(model.ngeom)
        if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    assert colliding == {FLOOR, *(foot_geom(foot) for foot in TALOS_FEET)}


def test_the_measured_base_is_pyclik_s_quaternion_order(
    talos: KinematicTree, plant: FloatingTreePlant, standing: FloatArray
) -> None:
    q = standing.copy()
    tilted = np.array([0.1, -0.2, 0.3, 0.9])
    q[3:7] = tilted / np.linalg.norm(tilted)
    assert plant.reset(q) == pytest.approx(q, abs=1e-15)
    for sole in SOLES:
        assert plant.frame_pose(q, sole) == pytest.approx(talos.frame_pose(q, sole), abs=1e-12)


def test_half_sitting_held_for_two_seconds_stands(
    plant: FloatingTreePlant, standing: FloatArray
) -> None:
    report = held(plant, standing, lambda t: standing, 2.0)
    assert report.stood, report.reasons()
    assert report.smallest_margin > 0.05
    assert np.max(report.position_drift) < 0.001
    # Half-sitting tilts each sole by 0.0017 rad; on the floor the feet lie flat.
    assert np.max(report.rotation_drift) < 0.003
    assert np.min(report.normal_forces) > 0.25 * report.weight
    last_second = report.time >= 1.0
    carried = report.normal_forces[last_second].sum(axis=1).mean()
    assert carried == pytest.approx(report.weight, rel=0.02)


def test_a_slow_motion_of_the_right_arm_stays_standing(
    talos: KinematicTree, plant: FloatingTreePlant, standing: FloatArray
) -> None:
    moves = {"arm_right_1_joint": 0.5, "arm_right_2_joint": -0.4, "arm_right_4_joint": -0.6}
    columns = [7 + talos.joint_index(joint) for joint in moves]

    def reference(t: float) -> FloatArray:
        moved = standing.copy()
        moved[columns] += np.array(list(moves.values())) * (1 - np.cos(np.pi * t / 1.5)) / 2
        return moved

    report = held(plant, standing, reference, 1.5)
    assert report.stood, report.reasons()
    assert report.smallest_margin > 0.05
    assert np.max(report.position_drift) < 0.001
    assert report.reasons() == ()
    # The arm moved: its weight moved the CoM.
    assert np.ptp(report.com_ground[:, 1]) > 0.005


def test_leaning_far_falls_and_the_report_says_when(
    talos: KinematicTree, plant: FloatingTreePlant, standing: FloatArray
) -> None:
    lean = standing.copy()
    for side in ("left", "right"):
        lean[7 + talos.joint_index(f"leg_{side}_3_joint")] -= 1.0
    report = held(plant, standing, lambda t: standing + (lean - standing) * min(1.0, t / 0.3), 1.0)
    assert not report.stood
    assert set(report.contact_lost) == set(SOLES)
    assert report.left_polygon_at is not None
    assert report.fell_at is not None
    assert report.left_polygon_at < report.fell_at < 1.0
    reasons = " ".join(report.reasons())
    assert report.record()["reasons"] == list(report.reasons())
    assert (
        f"foot 'left_sole_link' lost contact at t = {report.contact_lost[SOLES[0]]:.3f} s"
        in reasons
    )
    assert "left the support polygon" in reasons
    assert "the robot fell" in reasons


def test_a_fall_under_a_stack_degrades_its_verdict(
    talos: KinematicTree, plant: FloatingTreePlant, standing: FloatArray
) -> None:
    bowed = standing[7:].copy()
    for side in ("left", "right"):
        bowed[talos.joint_index(f"leg_{side}_3_joint")] -= 1.0
    stack = Stack(talos, [[PostureTask(talos, bowed, gain=10.0)]])
    run = simulate_stack_physics(stack, plant, standing, solver="dls", duration=1.0)
    assert run.stance is not None
    assert not run.stance.stood
    assert run.verdict.verdict is Verdict.DEGRADED
    assert set(run.stance.reasons()) <= set(run.verdict.reasons)


def test_a_report_before_any_physics_step_is_a_one_line_error(
    plant: FloatingTreePlant, standing: FloatArray
) -> None:
    plant.reset(standing)
    with pytest.raises(InvalidInputError, match="ran no physics step"):
        StanceReport.of(plant)


def test_effort_limits_are_the_urdf_s(talos: KinematicTree, plant: FloatingTreePlant) -> None:
    efforts = urdf_effort_limits(talos, TALOS_URDF)
    assert efforts[talos.joint_index("leg_left_4_joint")] == 300.0
    assert efforts[talos.joint_index("arm_right_5_joint")] == 3.0
    assert np.array_equal(plant.torque_limits, efforts)


def test_a_stack_on_the_standing_twin_measures_the_base_and_reports_the_stance(
    talos: KinematicTree, plant: FloatingTreePlant, standing: FloatArray
) -> None:
    stack = Stack(talos, [[PostureTask(talos, standing[7:], gain=5.0)]])
    run = simulate_stack_physics(stack, plant, standing, solver="dls", duration=0.5)
    assert run.stance is not None
    assert run.stance.stood, run.stance.reasons()
    # The base in the loop is the twin's measured one, the reference's too: the stack's v
    # of the base is not integrated into a command.
    series = run.run.series
    assert np.array_equal(series.references[:, :7], series.positions[:, :7])
    # A posture task asks nothing of the base: only the physics moved it.
    assert abs(series.positions[-1, 2] - standing[2]) > 1e-4


def test_a_floating_tree_without_inertials_is_a_one_line_error() -> None:
    bare = KinematicTree.from_urdf(
        '<robot name="bare"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="b"/><limit lower="-1" upper="1" velocity="1" effort="1"/>'
        "</joint></robot>",
        floating_base=True,
    )
    with pytest.raises(InvalidInputError, match="bare: a floating tree") as caught:
        tree_mjcf(bare)
    assert "\n" not in str(caught.value)


def test_feet_on_a_fixed_base_or_an_unknown_frame_are_refused() -> None:
    fixed = random_tree(np.random.default_rng(0), floating_base=False)
    with pytest.raises(InvalidInputError, match="fixed base"):
        tree_mjcf(fixed, contacts=[FootContact("link0", 0.2, 0.1)])
    floating = random_tree(np.random.default_rng(0), floating_base=True)
    with pytest.raises(InvalidInputError, match="unknown frame 'heel'"):
        tree_mjcf(floating, contacts=[FootContact("heel", 0.2, 0.1)])
    with pytest.raises(InvalidInputError, match="FloatingTreePlant: the tree random is on a fixed"):
        FloatingTreePlant(fixed, [])


def test_the_support_margin_is_signed_distance_to_the_hull() -> None:
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    assert support_margin(np.array([0.5, 0.25]), square) == pytest.approx(0.25)
    assert support_margin(np.array([1.5, 0.5]), square) == pytest.approx(-0.5)
    assert support_margin(np.array([0.5, 0.5]), square[:2]) == -np.inf
