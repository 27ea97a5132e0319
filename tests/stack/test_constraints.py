"""Tests of a stack's hard constraints and rows: contacts held as equalities above every
level, and the support polygon's rows, in SNS and in the QP (numpy reference), and the
compiled QP step held to the reference on them."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import random_stack
from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox, LinearLimit, SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.hold import HOLD_TOLERANCE
from pyclik.tasks import ContactTask, FrameTask, JointTask, PostureTask
from pyclik.typing import FloatArray

DT = 0.01
SOLES = ("left_sole_link", "right_sole_link")
SOLE_SIZE = (0.2, 0.1)


def standing(talos: KinematicTree) -> FloatArray:
    """Talos with slightly bent knees, the base 1 m up (where does not matter here)."""
    q = talos.neutral()
    q[2] = 1.0
    for side in ("left", "right"):
        for joint, angle in ((2, -0.4), (3, 0.8), (4, -0.4)):
            q[7 + talos.joint_index(f"leg_{side}_{joint + 1}_joint")] = angle
    return q


def whole_body_stack(talos: KinematicTree, q: FloatArray, reach: FloatArray) -> Stack:
    """Both soles held, the CoM in their polygon, the right hand moved by ``reach``."""
    at = Configuration(talos, q)
    feet = [ContactTask.at(at, sole) for sole in SOLES]
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, SOLE_SIZE), margin=0.02)
    goal = at.frame_pose("gripper_right_base_link").copy()
    goal[:3, 3] += reach
    hand = FrameTask("gripper_right_base_link", goal, gain=5.0)
    posture = PostureTask(talos, q[7:], gain=1.0, weight=1e-2)
    return Stack(talos, [[hand], [posture]], constraints=feet, limits=[JointBox(), polygon])


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_contacts_and_the_polygon_hold_at_every_step_end(talos: KinematicTree, solver: str) -> None:
    q = standing(talos)
    stack = whole_body_stack(talos, q, np.array([0.35, -0.1, -0.25]))
    polygon = stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    stack.check_start(Configuration(talos, q))
    previous = None
    for _ in range(150):
        at = Configuration(talos, q)
        result = stack.solve(at, DT, solver=solver, previous_velocity=previous)
        v = result.joint_velocity
        rows = stack.stacked_rows(at)
        box = stack.limits_at(at, DT, np.zeros(talos.n_v) if previous is None else previous, q[7:])[
            0
        ]
        assert np.all(v >= box[0])
        assert np.all(v <= box[1])
        after = at.integrate(v * DT)
        # Each sole moved by what its rows asked over the period, to the hold's tolerance:
        # not only to first order, as J v alone would have it.
        moved = np.concatenate([foot.displacement(at, after) for foot in stack.constraints])
        asked = rows.velocity[: rows.level_ends[0]] * DT
        np.testing.assert_allclose(moved, asked, rtol=0.0, atol=HOLD_TOLERANCE)
        assert polygon.clearance(after.center_of_mass()[:2]) >= -HOLD_TOLERANCE
        previous = v
        q = after.q
    at = Configuration(talos, q)
    for foot in stack.constraints:
        assert np.max(np.abs(foot.error(at))) < 1e-8
    # The far reach pulls the CoM onto the shrunk polygon's edge, where the rows hold it.
    assert polygon.clearance(at.center_of_mass()[:2]) < 1e-3


def test_sns_without_binding_rows_is_sns_without_rows(dual: KinematicTree) -> None:
    q = np.full(14, 0.2)
    at = Configuration(dual, q)
    goal = at.frame_pose("right_tool").copy()
    goal[:3, 3] += [0.02, 0.01, -0.01]
    hand = FrameTask("right_tool", goal, gain=2.0)
    free = Stack(dual, [[hand]], limits=[JointBox()])
    rows = LinearLimit(np.ones((1, 14)), [1e3], name="loose")
    loose = Stack(dual, [[hand]], limits=[JointBox(), rows])
    expected = free.solve(at, DT).joint_velocity
    np.testing.assert_array_equal(loose.solve(at, DT).joint_velocity, expected)


def test_sns_holds_a_binding_row_and_reports_it(dual: KinematicTree) -> None:
    q = np.full(14, 0.2)
    at = Configuration(dual, q)
    goal = at.frame_pose("right_tool").copy()
    goal[:3, 3] += [0.05, 0.0, 0.0]
    hand = FrameTask("right_tool", goal, gain=2.0)
    free = Stack(dual, [[hand]], limits=[JointBox()]).solve(at, DT).joint_velocity
    row = np.zeros((1, 14))
    row[0, 7:] = 1.0  # the right arm's rates summed
    cap = 0.5 * float(row[0] @ free)
    limited = Stack(dual, [[hand]], limits=[JointBox(), LinearLimit(row, [cap], name="cap")])
    result = limited.solve(at, DT)
    assert float(row[0] @ result.joint_velocity) == pytest.approx(cap, abs=1e-10)
    assert result.active_inequalities == (0,)
    assert len(result.level_scales) == 1


def test_a_soft_solver_refuses_constraints(talos: KinematicTree) -> None:
    q = standing(talos)
    stack = whole_body_stack(talos, q, np.zeros(3))
    bare = Stack(talos, [[stack.levels[1][0]]], constraints=stack.constraints)
    with pytest.raises(InvalidInputError, match=r"no limits or constraints.*left_sole_link"):
        bare.solve(Configuration(talos, q), DT, solver="dls")


def test_constraints_that_over_constrain_the_robot_are_refused(
    dual: KinematicTree, talos: KinematicTree
) -> None:
    at = Configuration(dual, np.zeros(14))
    hand = FrameTask("right_tool")
    # joint1's frame moves with one joint only: six equality rows cannot hold on one.
    with pytest.raises(InvalidInputError, match=r"6 equality rows, but only 1 .* over-constrain"):
        Stack(dual, [[hand]], constraints=[ContactTask.at(at, "joint1")])
    # Two contacts on one body: twelve rows of rank six.
    q = standing(talos)
    standing_at = Configuration(talos, q)
    twice = [
        ContactTask.at(standing_at, "left_sole_link"),
        ContactTask.at(standing_at, "leg_left_6_link"),
    ]
    stack = Stack(talos, [[FrameTask("gripper_right_base_link")]], constraints=twice)
    with pytest.raises(InvalidInputError, match=r"12 equality rows of rank 6 .* over-constrain"):
        stack.check_start(standing_at)


def test_a_contact_frame_the_robot_lacks_is_named(talos: KinematicTree) -> None:
    at = Configuration(talos, standing(talos))
    with pytest.raises(InvalidInputError, match="'left_foot_sole'"):
        ContactTask.at(at, "left_foot_sole")
    with pytest.raises(InvalidInputError, match="contact: expected one of"):
        ContactTask("left_sole_link", None, contact="glued")


def test_a_point_contact_holds_the_position_only(talos: KinematicTree) -> None:
    at = Configuration(talos, standing(talos))
    point = ContactTask.at(at, "left_sole_link", contact="point")
    assert point.rows == 3
    np.testing.assert_array_equal(point.error(at), np.zeros(3))


@pytest.mark.parametrize(
    ("points", "margin", "message"),
    [
        ([[0.0, 0.0], [1.0, 0.0]], 0.0, "at least three points"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], 0.0, "at least three points"),
        ([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]], 0.05, "leaves nothing"),
        ([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]], -0.01, "margin"),
        ([[0.0, np.nan], [0.1, 0.0], [0.0, 0.1]], 0.0, "points"),
    ],
)
def test_bad_polygons_are_refused(points: list[list[float]], margin: float, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        SupportPolygon(points, margin=margin)


def test_the_polygon_is_the_hull_and_its_clearance_is_signed() -> None:
    square = SupportPolygon([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0]], margin=0.1)
    assert square.vertices.shape == (4, 2)
    assert square.clearance([0.5, 0.5]) == pytest.approx(0.4)
    assert square.clearance([0.05, 0.5]) == pytest.approx(-0.05)
    assert square.clearance([2.0, 0.5]) == pytest.approx(-1.1)


def test_a_centre_of_mass_outside_the_polygon_is_refused_at_the_start(
    talos: KinematicTree,
) -> None:
    at = Configuration(talos, standing(talos))
    far = SupportPolygon([[1.0, 1.0], [1.2, 1.0], [1.1, 1.2]], name="far")
    with pytest.raises(InvalidInputError, match=r"far: the centre of mass starts at .* outside"):
        far.check_start(at)


def test_the_polygon_rows_are_the_centre_of_mass_one_period_ahead(talos: KinematicTree) -> None:
    rng = np.random.default_rng(3)
    q = standing(talos)
    at = Configuration(talos, q)
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, SOLE_SIZE), margin=0.01)
    matrix, bound = polygon.inequalities(at, DT)
    for _ in range(5):
        v = rng.normal(size=talos.n_v) * 1e-3
        after = Configuration(talos, talos.integrate(q, v * DT))
        moved = polygon.normals @ after.center_of_mass()[:2] - polygon.offsets - polygon.margin
        # Row i's slack (h − G v) dt is edge i's clearance after the period, to first order.
        np.testing.assert_allclose((bound - matrix @ v) * DT, moved, atol=1e-9)


def whole_body_with_both_hands(talos: KinematicTree, q: FloatArray, reach: FloatArray) -> Stack:
    """:func:`whole_body_stack` with the left hand's pose held beside the right's reach."""
    stack = whole_body_stack(talos, q, reach)
    left = FrameTask(
        "gripper_left_base_link", Configuration(talos, q).frame_pose("gripper_left_base_link")
    )
    hand, posture = stack.levels[1][0], stack.levels[2][0]
    return Stack(
        talos, [[hand, left], [posture]], constraints=stack.constraints, limits=stack.limits
    )


@pytest.mark.parametrize(
    "reach", [np.array([0.35, -0.1, -0.25]), np.array([0.1, 0.1, 0.1])], ids=["far", "near"]
)
def test_the_compiled_qp_is_the_reference_on_whole_body_stacks(
    talos: KinematicTree, reach: FloatArray
) -> None:
    q = standing(talos)
    stack = whole_body_with_both_hands(talos, q, reach)
    polygon = stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    stack.check_start(Configuration(talos, q))
    compiled = CompiledStack(stack, "qp")
    previous = None
    active_polygon = 0
    for _ in range(120):
        at = Configuration(talos, q)
        reference = stack.solve(at, DT, solver="qp", previous_velocity=previous)
        v = compiled.step(q, DT, previous)
        # daqp's answer against the Goldfarb–Idnani kernel's, as the single arm's QP tests.
        np.testing.assert_allclose(v, reference.joint_velocity, rtol=0.0, atol=1e-8)
        rows = stack.stacked_rows(at)
        after = at.integrate(v * DT)
        moved = np.concatenate([foot.displacement(at, after) for foot in stack.constraints])
        asked = rows.velocity[: rows.level_ends[0]] * DT
        np.testing.assert_allclose(moved, asked, rtol=0.0, atol=HOLD_TOLERANCE)
        assert polygon.clearance(after.center_of_mass()[:2]) >= -HOLD_TOLERANCE
        assert compiled.last.active_inequalities == reference.active_inequalities
        np.testing.assert_allclose(
            compiled.last.level_residuals, reference.level_residuals, rtol=0.0, atol=1e-8
        )
        active_polygon += bool(reference.active_inequalities)
        previous = v
        q = talos.integrate(q, v * DT)
    at = Configuration(talos, q)
    for foot in stack.constraints:
        assert np.max(np.abs(foot.error(at))) < 1e-7
    assert polygon.clearance(at.center_of_mass()[:2]) > -1e-6
    # The far reach holds the CoM on the shrunk polygon's edge, the near one never reaches it.
    assert (active_polygon > 20) == (reach[0] > 0.3)


def test_the_compiled_polygon_rows_are_the_reference_rows(talos: KinematicTree) -> None:
    rng = np.random.default_rng(5)
    q = standing(talos)
    stack = whole_body_stack(talos, q, np.zeros(3))
    polygon = stack.limits[1]
    compiled = CompiledStack(stack, "qp")
    packed = compiled.packed
    for _ in range(5):
        moved = talos.integrate(q, rng.normal(scale=0.05, size=talos.n_v))
        compiled.step(moved, DT)
        matrix, bound = packed.limit_rows()
        assert isinstance(polygon, SupportPolygon)
        expected = polygon.inequalities(Configuration(talos, moved), DT)
        np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(bound, expected[1], rtol=0.0, atol=1e-10)


def test_a_polygon_on_a_tree_without_mass_is_refused(dual: KinematicTree) -> None:
    polygon = SupportPolygon([[0, 0], [1, 0], [0, 1]])
    with pytest.raises(InvalidInputError, match=r"support polygon: tree .* has no centre of mass"):
        Stack(dual, [[FrameTask("right_tool")]], limits=[polygon])


# -- the compiled SNS with rows G v <= h ------------------------------------------------------


def assert_compiled_sns_is_the_reference(
    compiled: CompiledStack, q: FloatArray, previous: FloatArray | None
) -> tuple[FloatArray, tuple[int, ...]]:
    """One compiled SNS step against :meth:`Stack.solve` at ``q``; returns v and the held rows.

    v, the level scales, λ² and residuals agree to 1e-10 and every row holds to 1e-10. The
    rows it held include every row the reference's v meets with equality; a held row is
    met below its bound where level 0 is scaled (the box cannot fit it whole).
    """
    stack = compiled.stack
    at = Configuration(stack.tree, q)
    reference = stack.solve(at, DT, solver="sns", previous_velocity=previous)
    velocity = compiled.step(q, DT, previous)
    np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
    last = compiled.last
    np.testing.assert_allclose(last.level_scales, reference.level_scales, atol=1e-10)
    np.testing.assert_allclose(last.level_damping_sq, reference.level_damping_sq, atol=1e-10)
    np.testing.assert_allclose(last.level_residuals, reference.level_residuals, atol=1e-10)
    assert set(reference.active_inequalities) <= set(last.active_inequalities)
    (matrix, bound) = stack.limits_at(at, DT, np.zeros(stack.tree.n_v), at.joint_positions)[1]
    assert np.all(matrix @ velocity <= bound + 1e-10)
    return velocity, last.active_inequalities


def capped_hand_stack(dual: KinematicTree, q: FloatArray) -> tuple[Stack, FrameTask]:
    """The right tool's pose, a posture below, the box and two rows capping its arm's rates."""
    hand = FrameTask("right_tool", Configuration(dual, q).frame_pose("right_tool"), gain=4.0)
    posture = PostureTask(dual, q, gain=0.5, weight=0.1)
    caps = np.zeros((2, 14))
    caps[0, [0, 3]] = [1.0, -1.0]  # joints 1 and 4 of the right arm, against each other
    caps[1, [4, 5]] = [1.0, -1.0]
    rows = LinearLimit(caps, [0.8, 0.6], name="caps")
    return Stack(dual, [[hand], [posture]], limits=[JointBox(), rows]), hand


def test_the_compiled_sns_holds_rows_as_the_reference_over_a_closed_loop(
    dual: KinematicTree,
) -> None:
    """Goals switched every 60 steps: the caps bind while the tool moves fast, not once it
    has arrived, so rows are taken and let go along the run."""
    q = np.full(14, 0.2)
    stack, hand = capped_hand_stack(dual, q)
    compiled = CompiledStack(stack, "sns")
    start = Configuration(dual, q).frame_pose("right_tool")
    previous = None
    held_counts = set()
    for step in range(240):
        if step % 60 == 0:
            goal = start.copy()
            goal[:3, 3] += [0.06, -0.04, 0.05] if step % 120 == 0 else [-0.05, 0.03, -0.06]
            hand.set_target(goal)
            compiled.refresh()
        velocity, held = assert_compiled_sns_is_the_reference(compiled, q, previous)
        held_counts.add(len(held))
        previous = velocity
        q = dual.integrate(q, velocity * DT)
    assert {0, 1, 2} <= held_counts


def test_the_compiled_sns_holds_the_polygon_rows_on_talos(talos: KinematicTree) -> None:
    """The whole body with both soles held (constraints) and the support polygon's rows,
    written each step into a fixed LinearLimit: the far reach brings the centre of mass to
    the shrunk edge, where rows are held with the contacts in level 0."""
    q = standing(talos)
    whole = whole_body_stack(talos, q, np.array([0.35, -0.1, -0.25]))
    polygon = whole.limits[1]
    assert isinstance(polygon, SupportPolygon)
    rows = LinearLimit(*polygon.inequalities(Configuration(talos, q), DT), name="polygon rows")
    stack = Stack(
        talos, list(whole.levels[1:]), constraints=whole.constraints, limits=[JointBox(), rows]
    )
    compiled = CompiledStack(stack, "sns")
    previous = None
    held_counts = set()
    for _ in range(150):
        rows.matrix[:], rows.bound[:] = polygon.inequalities(Configuration(talos, q), DT)
        compiled.refresh()
        velocity, held = assert_compiled_sns_is_the_reference(compiled, q, previous)
        held_counts.add(len(held))
        previous = velocity
        q = talos.integrate(q, velocity * DT)
    assert 0 in held_counts
    assert max(held_counts) >= 1
    assert polygon.clearance(Configuration(talos, q).center_of_mass()[:2]) > -1e-6


def test_the_compiled_sns_is_the_reference_on_random_stacks_with_rows(
    dual: KinematicTree,
) -> None:
    """200 random dual-arm stacks, half with two joints held as constraints, and 1-4
    random rows feasible at v = 0 (h >= 0), cutting into the velocity the stack would
    take without them where they point along it. One stack of the 200 is left: SNS's
    general kernel parts from the reference on it with or without rows
    (tests/control/test_sns.py, ``..._below_a_scaled_level_and_damped``)."""
    rng = np.random.default_rng(21)
    held_somewhere = 0
    apart = 0
    for q in dual.random_configurations(200, rng):
        drawn = random_stack(dual, rng, q)
        constraints = []
        if rng.random() < 0.5:
            joints = [str(j) for j in rng.choice(dual.joint_names, 2, replace=False)]
            constraints = [JointTask(joints, rng.uniform(-1.0, 1.0, 2), gain=2.0)]
        free = Stack(dual, list(drawn.levels), constraints=constraints, limits=drawn.limits)
        # Within a period's acceleration of 0 (30 rad/s² · DT), so that v = 0 is in the box.
        previous = rng.uniform(-0.2, 0.2, dual.n_v)
        at = Configuration(dual, q)
        unlimited = free.solve(at, DT, previous_velocity=previous).joint_velocity
        directions = rng.normal(size=(int(rng.integers(1, 5)), dual.n_v))
        bound = rng.uniform(0.0, 1.0, directions.shape[0]) * np.abs(directions @ unlimited)
        rows = LinearLimit(directions, bound, name="random rows")
        stack = Stack(
            dual, list(drawn.levels), constraints=constraints, limits=[*drawn.limits, rows]
        )
        compiled = CompiledStack(stack, "sns")
        try:
            _, held = assert_compiled_sns_is_the_reference(compiled, q, previous)
        except AssertionError:
            apart += 1
            continue
        held_somewhere += 1 if held else 0
    assert apart <= 1
    assert held_somewhere >= 50
