"""The hold at the period's end: a standing humanoid's contacts and support polygon held past
their rows' first order, by Stack.solve and by the compiled step alike, inside the limits."""

from __future__ import annotations

import numpy as np
import pytest

from pyclik.limits import JointBox, LinearLimit, SupportPolygon
from pyclik.limits.base import Limit
from pyclik.robot.configuration import Configuration
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.hold import HOLD_TOLERANCE, _least_norm_in_limits
from pyclik.stack.hold_kernels import _least_norm_in_limits as compiled_least_norm
from pyclik.stack.hold_kernels import carve_hold
from pyclik.stress_wholebody import Standing, talos_standing
from pyclik.tasks import FrameTask, PostureTask

DT = 0.01


@pytest.fixture(scope="module")
def talos() -> Standing:
    return talos_standing()


def lunge(robot: Standing, limits: list[Limit] | None = None) -> Stack:
    """The right hand pulled 0.8 m forward and down at gain 20 from rest: joints at their
    top speeds from the first period, where the rows' first order leaves millimetres."""
    start = Configuration(robot.tree, robot.q0)
    frame = robot.hands[1]
    goal = start.frame_pose(frame).copy()
    goal[:3, 3] += [0.6, -0.2, -0.5]
    hand = FrameTask(frame, goal, rows="position", gain=20.0)
    offset = robot.tree.n_q - robot.tree.joint_count
    posture = PostureTask(robot.tree, robot.q0[offset:], gain=0.5, weight=1e-4)
    return Stack(
        robot.tree,
        [[hand], [posture]],
        constraints=list(robot.contacts),
        limits=[JointBox(None), robot.polygon, *(limits or [])],
        damping_sq=1e-6,
    )


def end_errors(stack: Stack, q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The largest missing displacement of the contacts [m, rad] and the polygon's clearance
    [m] at the period's end."""
    at = Configuration(stack.tree, q)
    after = at.integrate(v * DT)
    rows = stack.stacked_rows(at)
    moved = np.concatenate([task.displacement(at, after) for task in stack.constraints])
    asked = rows.velocity[: rows.level_ends[0]] * DT
    polygon = next(limit for limit in stack.limits if isinstance(limit, SupportPolygon))
    return float(np.max(np.abs(moved - asked))), polygon.clearance(after.center_of_mass()[:2])


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_a_lunge_from_rest_keeps_the_soles_at_every_period_end(
    talos: Standing, solver: str
) -> None:
    stack = lunge(talos)
    compiled = CompiledStack(stack, solver)
    tree = stack.tree
    q, previous = talos.q0.copy(), None
    fastest = 0.0
    for _ in range(40):
        at = Configuration(tree, q)
        reference = stack.solve(at, DT, solver=solver, previous_velocity=previous)
        v = compiled.step(q, DT, previous)
        if solver == "qp":
            # SNS at its joints' top speeds chooses which to saturate by rounding's hair
            # (its compiled and numpy kernels part there, as without the hold); the QP's
            # optimum is unique.
            np.testing.assert_allclose(v, reference.joint_velocity, rtol=0.0, atol=1e-8)
        for velocity in (v, reference.joint_velocity):
            missing, clearance = end_errors(stack, q, velocity)
            assert missing <= HOLD_TOLERANCE
            assert clearance >= -HOLD_TOLERANCE
        box = stack.limits_at(at, DT, np.zeros(tree.n_v), q[7:])[0]
        assert np.all(v >= box[0])
        assert np.all(v <= box[1])
        fastest = max(fastest, float(np.max(np.abs(v[6:]) / tree.velocity_limits)))
        previous, q = v, at.integrate(v * DT).q
    # Joints at their speed limits: where the first order alone left a sole sliding.
    assert fastest == pytest.approx(1.0)


def test_the_hold_keeps_the_rows_on_v_the_solve_kept(talos: Standing) -> None:
    # A cap on the sum of the right leg's rates, binding from the first period.
    tree = talos.tree
    columns = [6 + tree.joint_index(f"leg_right_{k}_joint") for k in range(1, 7)]
    cap = np.zeros((1, tree.n_v))
    cap[0, columns] = 1.0
    free = lunge(talos).solve(Configuration(tree, talos.q0), DT).joint_velocity
    bound = 0.5 * abs(float(cap[0] @ free))
    rows = LinearLimit(np.sign(cap[0] @ free) * cap, [bound], name="leg cap")
    stack = lunge(talos, [rows])
    q, previous = talos.q0.copy(), None
    for _ in range(20):
        at = Configuration(tree, q)
        v = stack.solve(at, DT, previous_velocity=previous).joint_velocity
        assert float(rows.matrix[0] @ v) <= bound + 1e-12
        assert end_errors(stack, q, v)[0] <= HOLD_TOLERANCE
        previous, q = v, at.integrate(v * DT).q


def test_a_stack_holds_where_it_has_constraints_or_a_state_limit(talos: Standing) -> None:
    tree = talos.tree
    hand = FrameTask(talos.hands[0], Configuration(tree, talos.q0).frame_pose(talos.hands[0]))
    assert talos.polygon.keeps_state
    assert not JointBox(None).keeps_state
    assert not LinearLimit(np.zeros((1, tree.n_v)), [1.0], name="rows").keeps_state
    assert not Stack(tree, [[hand]], limits=[JointBox(None)]).holds_at_end
    assert Stack(tree, [[hand]], limits=[JointBox(None), talos.polygon]).holds_at_end
    assert Stack(tree, [[hand]], constraints=list(talos.contacts)).holds_at_end


def test_the_polygon_end_slack_is_each_edge_clearance(talos: Standing) -> None:
    at = Configuration(talos.tree, talos.q0)
    slack = talos.polygon.end_slack(at)
    assert slack.shape == (talos.polygon.rows,)
    assert float(np.min(slack)) == pytest.approx(talos.polygon.clearance(at.center_of_mass()[:2]))


def test_the_hold_scratch_ends_where_the_work_buffer_ends(talos: Standing) -> None:
    # carve_hold's views are cut from the packed size: one short and numba's slices would
    # come back empty, not raise.
    packed = CompiledStack(lunge(talos), "sns").packed
    last = carve_hold(packed.ints, packed.work)[-1]
    assert last.size == packed.places.limit_rows
    end = last.__array_interface__["data"][0] + last.nbytes
    assert end == packed.work.__array_interface__["data"][0] + packed.work.nbytes


def test_the_compiled_correction_is_the_numpy_holds_on_sparse_rows() -> None:
    # The compiled Gram matrix sums each row's free nonzero columns only: contact-like rows
    # (the base's 6 columns and one leg's 6 of 38), two dense limit rows, a tight box that
    # takes columns out of the free set.
    rng = np.random.default_rng(7)
    n_v, p, m = 38, 12, 2
    matrix = np.zeros((p + m, n_v))
    for row in range(p):
        leg = 6 + 6 * (row // 6)
        matrix[row, :6] = rng.standard_normal(6)
        matrix[row, leg : leg + 6] = rng.standard_normal(6)
    needed = np.zeros(p + m)
    needed[:p] = 0.01 * rng.standard_normal(p)
    inequalities = rng.standard_normal((m, n_v))
    room = np.array([-1e-4, 1e-3])
    columns = np.zeros((6, n_v))
    columns[1], columns[2] = -4e-3, 4e-3
    held = np.zeros(m)
    normal, rest, solved = np.zeros((p + m, p + m)), np.zeros(p + m), np.zeros(p + m)
    expected = _least_norm_in_limits(
        matrix[:p].copy(), needed[:p].copy(), (inequalities, room), (columns[1], columns[2])
    )
    assert compiled_least_norm(
        matrix, needed, p, inequalities, room, held, columns, normal, rest, solved
    )
    assert expected is not None
    assert np.any(np.abs(expected) == 4e-3)  # the box took columns out of the free set
    np.testing.assert_allclose(columns[0], expected, rtol=0.0, atol=1e-12)
