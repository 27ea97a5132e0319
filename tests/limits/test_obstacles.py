"""Tests of CollisionLimit's obstacles: the rows against finite differences in q and in
time, the compiled rows and step against the numpy reference, a hand stopped by a static
ball and an arm pushed away by a moving one, and the input it refuses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pyclik.config import build_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.limits import CollisionLimit, JointBox
from pyclik.limits.collision import INACTIVE_BOUND
from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_shapes, humanoid_tree
from pyclik.robot.collision import Box, Capsule, CollisionModel, Sphere
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.stack_run import simulate_stack
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.hold import HOLD_TOLERANCE
from pyclik.tasks import FrameTask, PostureTask
from pyclik.trajectory.obstacles import Obstacle, PosePath, Scene
from pyclik.typing import FloatArray

DT = 0.01
MARGIN = 0.02
"""The safety distance of the tests' limits [m]."""

HAND = HUMANOID_TOOLS["right"]
HAND_AT_REST = np.array([0.386, -0.325, -0.244])
"""The right tool point at q = 0 [m], the hand's capsule reaching back from it along −x."""


@pytest.fixture(scope="module")
def humanoid() -> KinematicTree:
    return humanoid_tree()


@pytest.fixture(scope="module")
def model(humanoid: KinematicTree) -> CollisionModel:
    return CollisionModel(humanoid, humanoid_shapes())


def near_hand(x: float, y: float, z: float) -> FloatArray:
    """The point ``(x, y, z)`` [m] from the resting right tool point."""
    point: FloatArray = HAND_AT_REST + np.array([x, y, z])
    return point


def at_position(position: FloatArray) -> FloatArray:
    pose = np.eye(4)
    pose[:3, 3] = position
    return pose


BALL_ABOVE_HAND = Obstacle(
    "ball", Sphere(np.zeros(3), 0.03), PosePath.fixed(at_position(near_hand(0, 0, 0.12)))
)
"""A static ball 0.12 m above the right tool point at q = 0."""

FALLING_BALL = Obstacle(
    "falling",
    Sphere(np.zeros(3), 0.03),
    PosePath(
        np.array([0.0, 1.0]),
        np.array([near_hand(0.0, 0.0, 0.15), near_hand(0.0, 0.0, -0.05)]),
        np.array([np.eye(3), np.eye(3)]),
    ),
)
"""A ball falling at 0.2 m/s from 0.15 m above the resting right hand to 0.05 m below it."""

TUMBLING_BAR = Obstacle(
    "bar",
    Capsule(np.array([-0.05, 0.0, 0.0]), np.array([0.05, 0.0, 0.0]), 0.02),
    PosePath(
        np.array([0.0, 2.0]),
        np.array([near_hand(0.05, 0.1, 0.08), near_hand(-0.1, -0.05, 0.0)]),
        np.array(
            [np.eye(3), [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]]  # 90° about z
        ),
    ),
)
"""A capsule moving and turning near the hand: the twist's angular part matters."""

CRATE = Obstacle(
    "crate",
    Box(np.zeros(3), np.eye(3), np.array([0.05, 0.04, 0.03])),
    PosePath.fixed(at_position(near_hand(0.0, 0.12, -0.1))),
)


def limit_of(model: CollisionModel, scene: Scene, **settings: object) -> CollisionLimit:
    options: dict[str, object] = {"margin": MARGIN, "influence": 0.1, "gain": 10.0}
    options.update(settings)
    return CollisionLimit(model, scene=scene, **options)  # type: ignore[arg-type]


def test_every_link_meets_every_obstacle_or_only_the_listed_links(
    model: CollisionModel,
) -> None:
    scene = Scene([BALL_ABOVE_HAND, CRATE])
    every = limit_of(model, scene)
    # The torso's box meets the ball, not the crate (no kernel measures two boxes).
    assert every.rows == len(model.shape_pairs) + 2 * len(model.links) - 1
    assert every.obstacle_pairs[:3] == (("torso", "ball"), ("joint3", "ball"), ("joint3", "crate"))
    hands = limit_of(model, scene, obstacle_links=["joint14", "joint7"])
    assert hands.obstacle_links == ("joint7", "joint14")
    assert hands.rows == len(model.shape_pairs) + 4
    at = Configuration(model.tree, model.tree.neutral())
    distances = every.distances(at)
    np.testing.assert_allclose(distances[: len(model.shape_pairs)], hands.distances(at)[:-4])
    # The ball is 0.12 m above the tool point: minus its radius and the hand's.
    hand_ball = every.obstacle_pairs.index(("joint7", "ball"))
    hand_radius = model.shapes["joint7"][0].radius  # type: ignore[union-attr]
    assert distances[len(model.shape_pairs) + hand_ball] == pytest.approx(
        0.12 - 0.03 - hand_radius, abs=1e-12
    )


def test_obstacle_rows_are_the_rate_of_the_distances_in_q(model: CollisionModel) -> None:
    tree = model.tree
    limit = limit_of(model, Scene([BALL_ABOVE_HAND, TUMBLING_BAR, CRATE]), influence=10.0)
    limit.update(0.7, DT)
    rng = np.random.default_rng(5)
    for q in tree.random_configurations(3, rng):
        matrix, _ = limit.inequalities(Configuration(tree, q), DT)
        for _ in range(3):
            v = rng.normal(size=tree.n_v)
            step = 1e-6
            ahead, behind = (
                limit.distances(Configuration(tree, tree.integrate(q, sign * step * v)))
                for sign in (1.0, -1.0)
            )
            rate = (ahead - behind) / (2 * step)
            np.testing.assert_allclose(-matrix @ v, rate, atol=1e-5 * (1 + abs(rate).max()))


def test_the_bound_adds_the_obstacles_own_rate_of_the_distance(model: CollisionModel) -> None:
    """``h − ξ (d − d_s)`` is ``∂d/∂t`` at fixed q: central differences of the obstacles' time."""
    tree = model.tree
    limit = limit_of(model, Scene([FALLING_BALL, TUMBLING_BAR]), influence=10.0)
    rng = np.random.default_rng(6)
    for t, q in zip((0.3, 0.55, 1.2), tree.random_configurations(3, rng), strict=True):
        at = Configuration(tree, q)
        limit.update(t, DT)
        distances = limit.distances(at)
        _, bound = limit.inequalities(at, DT)
        step = 1e-6
        limit.update(t + step, DT)
        ahead = limit.distances(at)
        limit.update(t - step, DT)
        behind = limit.distances(at)
        rate = (ahead - behind) / (2 * step)
        own = bound - 10.0 * (distances - MARGIN)
        np.testing.assert_allclose(own, rate, rtol=0.0, atol=1e-6)
        obstacle_rows = slice(len(model.shape_pairs), None)
        assert np.max(np.abs(rate[obstacle_rows])) > 0.01, "the obstacles must move the rows"
        assert np.all(rate[: len(model.shape_pairs)] == 0.0)
    # After the last waypoint the ball holds still, and its rows lose their own rate.
    limit.update(2.5, DT)
    at = Configuration(tree, tree.neutral())
    _, bound = limit.inequalities(at, DT)
    np.testing.assert_allclose(bound, 10.0 * (limit.distances(at) - MARGIN), rtol=1e-14)


def test_the_end_slack_takes_the_obstacles_at_the_periods_end(model: CollisionModel) -> None:
    tree = model.tree
    at = Configuration(tree, tree.neutral())
    limit = limit_of(model, Scene([FALLING_BALL]))
    limit.update(0.4, 0.05)
    slack = limit.end_slack(at)
    limit.update(0.45, 0.0)
    np.testing.assert_allclose(slack, limit.distances(at) - MARGIN, rtol=1e-14)


def reaching_stack(tree: KinematicTree, limit: CollisionLimit, target: FloatArray) -> Stack:
    """The right hand sent to ``target`` (position rows), a posture at q = 0 below."""
    hand = FrameTask(HAND, at_position(target), rows="position", gain=2.0)
    posture = PostureTask(tree, tree.neutral(), gain=1.0, weight=1e-3)
    return Stack(tree, [[hand], [posture]], limits=[JointBox(), limit])


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_compiled_rows_and_step_are_the_numpy_reference(
    model: CollisionModel, solver: str
) -> None:
    tree = model.tree
    limit = limit_of(model, Scene([FALLING_BALL, TUMBLING_BAR, CRATE]), influence=0.15)
    stack = reaching_stack(tree, limit, near_hand(0.0, 0.05, 0.05))
    compiled = CompiledStack(stack, solver)
    q = tree.neutral()
    bound_some = False
    for k in range(80):
        t = k * DT
        velocity = compiled.step(q, DT, time=t)
        if k % 5 == 0:
            at = Configuration(tree, q)
            matrix, bound = compiled.packed.limit_rows()
            expected = limit.inequalities(at, DT)
            np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
            np.testing.assert_allclose(bound, expected[1], rtol=1e-12, atol=1e-12)
            reference = stack.solve(at, DT, solver=solver, time=t).joint_velocity
            np.testing.assert_allclose(velocity, reference, rtol=0.0, atol=1e-10)
            active = bound < INACTIVE_BOUND
            obstacle = np.arange(limit.rows) >= len(model.shape_pairs)
            near = np.abs(matrix @ velocity - bound) < 1e-9
            bound_some |= bool(np.any(near & active & obstacle))
        q = tree.integrate(q, velocity * DT)
    assert bound_some, "no obstacle row bound the step: the comparison tested nothing"


def closest_to(limit: CollisionLimit, stack: Stack, solver: str, steps: int) -> tuple[float, float]:
    """Over a closed loop from q = 0: the closest the hand comes to an obstacle, and the
    farthest its tool point moves from where it rests [m]."""
    tree = stack.tree
    compiled = CompiledStack(stack, solver)
    hand_rows = [i for i, (link, _) in enumerate(limit.obstacle_pairs) if link == "joint7"]
    first = len(limit.links)
    q = tree.neutral()
    closest, moved = np.inf, 0.0
    for k in range(steps):
        q = tree.integrate(q, compiled.step(q, DT, time=k * DT) * DT)
        # Measured where the obstacles are at the period's end, as the step held them.
        limit.update((k + 1) * DT, 0.0)
        at = Configuration(tree, q)
        closest = min(closest, float(np.min(limit.distances(at)[first:][hand_rows])))
        moved = max(moved, float(np.linalg.norm(at.frame_pose(HAND)[:3, 3] - HAND_AT_REST)))
    return closest, moved


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_a_hand_sent_through_a_static_ball_stops_at_the_margin(
    model: CollisionModel, solver: str
) -> None:
    tree = model.tree
    beyond = near_hand(0.0, 0.0, 0.25)
    free = limit_of(model, Scene([BALL_ABOVE_HAND]), obstacle_links=[], influence=0.1)
    closest, _ = closest_to(
        limit_of(model, Scene([BALL_ABOVE_HAND])), reaching_stack(tree, free, beyond), solver, 120
    )
    assert closest < 0.0, "without obstacle rows the hand must pass through the ball"
    limit = limit_of(model, Scene([BALL_ABOVE_HAND]))
    closest, _ = closest_to(limit, reaching_stack(tree, limit, beyond), solver, 120)
    assert closest >= MARGIN - HOLD_TOLERANCE
    assert closest < MARGIN + 2e-3, "the hand must be pulled to the margin"


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_a_falling_ball_pushes_the_resting_arm_away(model: CollisionModel, solver: str) -> None:
    tree = model.tree
    limit = limit_of(model, Scene([FALLING_BALL]))
    # The hand's task holds it where it rests: only the ball's rows move it.
    stack = reaching_stack(tree, limit, HAND_AT_REST)
    closest, moved = closest_to(limit, stack, solver, 100)
    assert closest >= MARGIN - HOLD_TOLERANCE
    # The ball's centre ends 0.05 m below the tool point: the hand must have left by about
    # the ball's radius, the hand's and the margin.
    assert moved > 0.05


def test_a_start_inside_an_obstacle_names_the_link_the_obstacle_and_the_distance(
    model: CollisionModel,
) -> None:
    at = Configuration(model.tree, model.tree.neutral())
    inside = Obstacle("stone", Sphere(np.zeros(3), 0.05), PosePath.fixed(at_position(HAND_AT_REST)))
    limit = limit_of(model, Scene([inside]))
    distance = limit.distances(at)[
        len(limit.links) + limit.obstacle_pairs.index(("joint7", "stone"))
    ]
    with pytest.raises(
        InvalidInputError,
        match=rf"^collision: link 'joint7' and obstacle 'stone' start {distance:.4g} m apart, "
        rf"closer than the margin 0.02 m$",
    ):
        limit.check_start(at)
    limit_of(model, Scene([BALL_ABOVE_HAND])).check_start(at)


def test_bad_obstacle_input_is_refused(model: CollisionModel) -> None:
    scene = Scene([BALL_ABOVE_HAND])
    with pytest.raises(InvalidInputError, match=r"obstacle_links: 'joint1' is not a link with"):
        limit_of(model, scene, obstacle_links=["joint1"])
    with pytest.raises(InvalidInputError, match=r"obstacle_links: expected a list of link names"):
        limit_of(model, scene, obstacle_links="joint7")
    with pytest.raises(InvalidInputError, match=r"collision: obstacle_links given without a scene"):
        CollisionLimit(model, obstacle_links=["joint7"])
    with pytest.raises(InvalidInputError, match=r"collision: scene: expected a Scene, got list"):
        CollisionLimit(model, scene=[BALL_ABOVE_HAND])  # type: ignore[arg-type]
    with pytest.raises(
        InvalidInputError, match=r"link 'torso' and obstacle 'crate': no distance kernel"
    ):
        limit_of(model, Scene([CRATE]), obstacle_links=["torso", "joint7"])
    limit = limit_of(model, scene)
    with pytest.raises(InvalidInputError, match=r"t \[s\]: expected a finite time"):
        limit.update(float("nan"), DT)
    with pytest.raises(InvalidInputError, match=r"collision: dt \[s\]: expected a number >= 0"):
        limit.update(0.5, -DT)
    lone = CollisionModel(model.tree, {"joint7": model.shapes["joint7"]})
    with pytest.raises(InvalidInputError, match=r"checks no pair of links and no obstacle"):
        CollisionLimit(lone, scene=scene, obstacle_links=[])
    assert CollisionLimit(lone, scene=scene).rows == 1


def test_the_file_gives_the_scene_to_the_limit(tmp_path: Path) -> None:
    data = {
        "robot": {"builtin": "humanoid_tree"},
        "tasks": [[{"type": "posture", "gains": 0.1, "target": "current"}]],
        "simulation": {"time": 1.0},
        "collision": {
            "limit": {
                "margin": MARGIN,
                "influence": 0.1,
                "gain": 10.0,
                "obstacle_links": ["joint5", "joint7"],
            }
        },
        "scene": {
            "obstacles": [
                {
                    "name": "ball",
                    "shape": {"type": "sphere", "center": [0, 0, 0], "radius": 0.03},
                    "path": [
                        {"time": 0.0, "position": (near_hand(0, 0, 0.15)).tolist()},
                        {"time": 1.0, "position": (near_hand(0, 0, -0.05)).tolist()},
                    ],
                }
            ]
        },
    }
    setup = build_tree_simulation(data, "run.yaml")
    (limit,) = [limit for limit in setup.stack.limits if isinstance(limit, CollisionLimit)]
    assert limit.scene is setup.scene
    assert limit.obstacle_links == ("joint5", "joint7")
    assert limit.moves_with_time
    # The loop moves the ball at every step: it comes down on the resting hand, which the
    # posture holds, and the limit moves the hand off (twice: each run starts at t = 0).
    for engine in ("compiled", "numpy"):
        run = simulate_stack(setup.stack, rate_hz=100.0, duration=1.0, engine=engine)
        closest = np.inf
        for t, q in zip(run.series.time, run.series.positions, strict=True):
            limit.update(float(t), 0.0)
            at = Configuration(setup.stack.tree, q)
            closest = min(closest, float(np.min(limit.distances(at)[len(limit.links) :])))
        assert MARGIN - HOLD_TOLERANCE <= closest < MARGIN + 1e-3
    bad = {**data, "collision": {"limit": {"obstacle_links": ["joint99"]}}}
    with pytest.raises(ConfigError, match=r"run.yaml: collision.limit.*'joint99'"):
        build_tree_simulation(bad, "run.yaml")
    inside = dict(data)
    inside["scene"] = {
        "obstacles": [
            {
                "name": "stone",
                "shape": {"type": "sphere", "center": [0, 0, 0], "radius": 0.05},
                "pose": {"position": HAND_AT_REST.tolist()},
            }
        ]
    }
    with pytest.raises(ConfigError, match=r"link 'joint7' and obstacle 'stone' start"):
        build_tree_simulation(inside, "run.yaml")
