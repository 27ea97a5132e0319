"""Tests of the support polygon's velocity damper (``SupportPolygon(..., gain=ξ)``): each
edge's clearance may shrink no faster than ξ times itself, in the numpy rows, in the
compiled kernel's and on a closed loop that brings the centre of mass to the shrunk edge."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox, SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.typing import FloatArray

DT = 0.01
SOLES = ("left_sole_link", "right_sole_link")
SOLE_SIZE = (0.2, 0.1)
FAR_REACH = np.array([0.35, -0.1, -0.25])
"""Where the right hand is sent [m]: far enough forward that the CoM reaches the edge."""


def standing(talos: KinematicTree) -> FloatArray:
    """Talos with slightly bent knees, the base 1 m up."""
    q = talos.neutral()
    q[2] = 1.0
    for side in ("left", "right"):
        for joint, angle in ((2, -0.4), (3, 0.8), (4, -0.4)):
            q[7 + talos.joint_index(f"leg_{side}_{joint + 1}_joint")] = angle
    return q


def reaching_stack(talos: KinematicTree, q: FloatArray, gain: float | None) -> Stack:
    """Both soles held, the CoM in their polygon (damper ``gain``), the right hand far out."""
    at = Configuration(talos, q)
    feet = [ContactTask.at(at, sole) for sole in SOLES]
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, SOLE_SIZE), margin=0.02, gain=gain)
    goal = at.frame_pose("gripper_right_base_link").copy()
    goal[:3, 3] += FAR_REACH
    hand = FrameTask("gripper_right_base_link", goal, gain=5.0)
    posture = PostureTask(talos, q[7:], gain=1.0, weight=1e-2)
    return Stack(talos, [[hand], [posture]], constraints=feet, limits=[JointBox(), polygon])


def clearances(stack: Stack, q: FloatArray, solver: str, steps: int) -> FloatArray:
    """The CoM's clearance to the shrunk polygon at each step of a closed loop [m]."""
    polygon = stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    talos = stack.tree
    previous = None
    found = []
    for _ in range(steps):
        at = Configuration(talos, q)
        found.append(polygon.clearance(at.center_of_mass()[:2]))
        v = stack.solve(at, DT, solver=solver, previous_velocity=previous).joint_velocity
        previous = v
        q = talos.integrate(q, v * DT)
    return np.array(found)


def test_the_damped_rows_let_each_clearance_shrink_at_the_gain(talos: KinematicTree) -> None:
    at = Configuration(talos, standing(talos))
    feet = dict.fromkeys(SOLES, SOLE_SIZE)
    stop = SupportPolygon.of_feet(at, feet, margin=0.01)
    damped = SupportPolygon.of_feet(at, feet, margin=0.01, gain=4.0)
    matrix, bound = damped.inequalities(at, DT)
    edges = damped.normals @ at.center_of_mass()[:2] - damped.offsets - damped.margin
    np.testing.assert_array_equal(matrix, stop.inequalities(at, DT)[0])
    np.testing.assert_allclose(bound, 4.0 * edges, rtol=1e-14)
    np.testing.assert_allclose(stop.inequalities(at, DT)[1], edges / DT, rtol=1e-14)


def test_a_gain_past_one_period_is_one_period(talos: KinematicTree) -> None:
    at = Configuration(talos, standing(talos))
    feet = dict.fromkeys(SOLES, SOLE_SIZE)
    stop = SupportPolygon.of_feet(at, feet, margin=0.01)
    fast = SupportPolygon.of_feet(at, feet, margin=0.01, gain=1e4)
    np.testing.assert_array_equal(fast.inequalities(at, DT)[1], stop.inequalities(at, DT)[1])


@pytest.mark.parametrize("gain", [0.0, -1.0, float("nan"), float("inf"), "fast"])
def test_a_gain_that_is_not_a_positive_rate_is_refused(gain: Any) -> None:
    with pytest.raises(InvalidInputError, match=r"square: gain \[1/s\]"):
        SupportPolygon([[0, 0], [1, 0], [1, 1], [0, 1]], gain=gain, name="square")


@pytest.mark.parametrize("gain", [None, 3.0], ids=["one period", "damped"])
def test_the_compiled_damped_rows_are_the_reference_rows(
    talos: KinematicTree, gain: float | None
) -> None:
    rng = np.random.default_rng(7)
    q = standing(talos)
    stack = reaching_stack(talos, q, gain)
    polygon = stack.limits[1]
    assert isinstance(polygon, SupportPolygon)
    compiled = CompiledStack(stack, "qp")
    for _ in range(4):
        moved = talos.integrate(q, rng.normal(scale=0.05, size=talos.n_v))
        compiled.step(moved, DT)
        matrix, bound = compiled.packed.limit_rows()
        expected = polygon.inequalities(Configuration(talos, moved), DT)
        np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(bound, expected[1], rtol=0.0, atol=1e-10)


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_damper_brings_the_centre_of_mass_to_the_edge_smoothly(
    talos: KinematicTree, solver: str
) -> None:
    gain = 2.0
    q = standing(talos)
    damped = clearances(reaching_stack(talos, q, gain), q, solver, 250)
    stopped = clearances(reaching_stack(talos, q, None), q, solver, 250)
    # Never past the shrunk edge, and it gets near it: the reach pulls the CoM there.
    assert np.min(damped) > -1e-6
    assert damped[-1] < 0.2 * damped[0]
    # Each step gives up at most ξ dt of what is left, to first order: the rows are linear
    # in v, the centre of mass's path is not (measured: 0.25 % more at the fastest step).
    shrink = damped[:-1] - damped[1:]
    assert np.all(shrink <= 1.01 * gain * DT * damped[:-1])
    # One period's rows let the CoM run at the edge and stop it there in one step.
    assert np.max(stopped[:-1] - stopped[1:]) > 3.0 * np.max(shrink)
