"""Tests of CollisionLimit: the velocity damper's rows against finite differences of the
distances, the compiled rows and step against the numpy reference, a run whose hands are
driven through each other, and the input it refuses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from helpers import TALOS_URDF
from pyclik.config import build_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.limits import CollisionLimit, JointBox
from pyclik.limits.collision import FAR_SLACK, INACTIVE_BOUND, _unpack, shape_levers
from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_shapes, humanoid_tree
from pyclik.robot.collision import Box, Capsule, CollisionModel, urdf_shapes
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import FrameTask, PostureTask
from pyclik.typing import FloatArray

DT = 0.01
MARGIN = 0.02
"""The safety distance of the tests' limits [m]."""


@pytest.fixture(scope="module")
def humanoid() -> KinematicTree:
    return humanoid_tree()


@pytest.fixture(scope="module")
def talos_model() -> CollisionModel:
    """Talos on a floating base with its URDF's collision meshes fitted as capsules."""
    tree = KinematicTree.from_urdf(TALOS_URDF, floating_base=True)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ROS_PACKAGE_PATH", str(TALOS_URDF.parents[3]))
        shapes = urdf_shapes(tree, TALOS_URDF)
    return CollisionModel(tree, shapes)


CROSSED_TARGETS = {
    HUMANOID_TOOLS["right"]: np.array([0.386, 0.15, -0.244]),
    HUMANOID_TOOLS["left"]: np.array([0.386, -0.15, -0.244]),
}
"""Where each hand is sent [m]: past the other, in front of the torso (at q = 0 they are
0.65 m apart at y = ∓0.325), so that the hands' capsules meet on the way."""


def target(position: FloatArray) -> FloatArray:
    """A pose at ``position`` (its rotation unused: position rows only)."""
    pose = np.eye(4)
    pose[:3, 3] = position
    return pose


def distances_along(limit: CollisionLimit, q: FloatArray, v: FloatArray, step: float) -> FloatArray:
    """The rows' distances at ``q`` moved by ``v · step`` [m]."""
    tree = limit.model.tree
    return limit.distances(Configuration(tree, tree.integrate(q, v * step)))


def assert_rows_are_the_distances_rate(limit: CollisionLimit, q: FloatArray, seed: int) -> None:
    """``−G v`` against central differences of the distances along random ``v``."""
    tree = limit.model.tree
    rng = np.random.default_rng(seed)
    matrix, _ = limit.inequalities(Configuration(tree, q), DT)
    for _ in range(3):
        v = rng.normal(size=tree.n_v)
        step = 1e-6
        rate = (distances_along(limit, q, v, step) - distances_along(limit, q, v, -step)) / (
            2 * step
        )
        np.testing.assert_allclose(-matrix @ v, rate, rtol=0.0, atol=1e-5 * (1 + abs(rate).max()))


def test_the_rows_are_the_rate_of_the_humanoids_distances(humanoid: KinematicTree) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    # An influence beyond every pair: every row active.
    limit = CollisionLimit(model, margin=MARGIN, influence=10.0)
    rng = np.random.default_rng(3)
    # Random configurations: at q = 0 the arms hang parallel to each other and to the
    # torso's faces, where the distances have kinks that central differences average.
    for seed, q in enumerate(humanoid.random_configurations(4, rng)):
        assert_rows_are_the_distances_rate(limit, q, seed)


def test_the_rows_are_the_rate_of_talos_distances(talos_model: CollisionModel) -> None:
    limit = CollisionLimit(talos_model, margin=0.0, influence=10.0)
    tree = talos_model.tree
    rng = np.random.default_rng(4)
    q = tree.random_configurations(1, rng)[0]
    assert_rows_are_the_distances_rate(limit, q, 0)


def test_pairs_beyond_the_influence_distance_give_inactive_rows(humanoid: KinematicTree) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    at = Configuration(humanoid, humanoid.neutral())
    limit = CollisionLimit(model, margin=MARGIN, influence=0.3, gain=5.0)
    distances = limit.distances(at)
    far = distances >= 0.3
    assert np.any(far)
    assert not np.all(far)
    matrix, bound = limit.inequalities(at, DT)
    assert np.all(matrix[far] == 0.0)
    assert np.all(bound[far] == INACTIVE_BOUND)
    np.testing.assert_allclose(bound[~far], 5.0 * (distances[~far] - MARGIN), rtol=1e-14)
    one_period = CollisionLimit(model, margin=MARGIN, influence=0.3).inequalities(at, DT)
    np.testing.assert_allclose(one_period[1][~far], (distances[~far] - MARGIN) / DT, rtol=1e-14)
    np.testing.assert_allclose(limit.end_slack(at), distances - MARGIN, rtol=1e-14)


def reaching_stack(tree: KinematicTree, limit: CollisionLimit | None) -> Stack:
    """Both hands sent past each other from q = 0 (:data:`CROSSED_TARGETS`), a posture below."""
    hands = [
        FrameTask(frame, target(position), rows="position", gain=2.0)
        for frame, position in CROSSED_TARGETS.items()
    ]
    posture = PostureTask(tree, tree.neutral(), gain=0.5, weight=1e-3)
    limits = [JointBox()] + ([] if limit is None else [limit])
    return Stack(tree, [hands, [posture]], limits=limits)


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_compiled_rows_and_step_are_the_numpy_reference(
    humanoid: KinematicTree, talos_model: CollisionModel, solver: str
) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    limit = CollisionLimit(model, margin=MARGIN, influence=0.2, gain=5.0)
    stack = reaching_stack(humanoid, limit)
    compiled = CompiledStack(stack, solver)
    q = humanoid.neutral()
    bound_some = False
    for k in range(120):
        at = Configuration(humanoid, q)
        velocity = compiled.step(q, DT)
        if k % 8 == 0:
            matrix, bound = compiled.packed.limit_rows()
            expected = limit.inequalities(at, DT)
            np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
            np.testing.assert_allclose(bound, expected[1], rtol=1e-12, atol=1e-12)
            reference = stack.solve(at, DT, solver=solver).joint_velocity
            np.testing.assert_allclose(velocity, reference, rtol=0.0, atol=1e-12)
            active = bound < INACTIVE_BOUND
            bound_some |= bool(np.any(np.abs(matrix[active] @ velocity - bound[active]) < 1e-9))
        q = humanoid.integrate(q, velocity * DT)
    assert bound_some, "no collision row bound the step: the comparison tested nothing"
    # Talos's fitted capsules through the same kernel.
    talos_limit = CollisionLimit(talos_model, margin=0.0, influence=0.1)
    tree = talos_model.tree
    talos_stack = Stack(
        tree, [[PostureTask(tree, tree.neutral()[7:], gain=1.0)]], limits=[talos_limit]
    )
    talos_compiled = CompiledStack(talos_stack, solver)
    q = tree.neutral()
    talos_compiled.step(q, DT)
    expected = talos_limit.inequalities(Configuration(tree, q), DT)
    matrix, bound = talos_compiled.packed.limit_rows()
    np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(bound, expected[1], rtol=1e-12, atol=1e-12)


def pair_motions(model: CollisionModel, before: FloatArray, after: FloatArray) -> FloatArray:
    """Each pair's bound on how far its two shapes move from ``before`` to ``after`` [m]."""
    motions = shape_levers(model) @ np.abs(after - before)
    first = np.cumsum([0, len(model.capsule_frames), len(model.sphere_frames)])
    pairs = model.shape_pairs
    return motions[first[pairs[:, 0]] + pairs[:, 1]] + motions[first[pairs[:, 2]] + pairs[:, 3]]


@pytest.mark.parametrize("size", [0.001, 0.01, 0.1, 1.0])
def test_no_pair_comes_closer_than_its_distance_less_the_motion_bound(
    humanoid: KinematicTree, size: float
) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    limit = CollisionLimit(model, margin=0.0, influence=10.0)
    rng = np.random.default_rng(5)
    for q in humanoid.random_configurations(20, rng):
        # Every joint turned by the same amount, either way: the shapes' worst case.
        after = q + size * rng.choice([-1.0, 1.0], size=q.shape[0])
        distances = limit.distances(Configuration(humanoid, q))
        moved = limit.distances(Configuration(humanoid, after))
        assert np.all(moved >= distances - pair_motions(model, q, after))


def test_the_bound_lets_a_far_pair_go_unmeasured_only_where_it_stays_beyond(
    humanoid: KinematicTree,
) -> None:
    """A pair just outside the bound at the kernels' last measure skips, just inside measures."""
    model = CollisionModel(humanoid, humanoid_shapes())
    rng = np.random.default_rng(6)
    measure = CollisionLimit(model, margin=0.0, influence=10.0)
    # A start with every pair apart: the posture there asks for no motion.
    start = next(
        q
        for q in humanoid.random_configurations(50, rng)
        if np.all(measure.distances(Configuration(humanoid, q)) > 0.0)
    )
    after = start + rng.uniform(-0.01, 0.01, size=start.shape[0])
    distances = measure.distances(Configuration(humanoid, start))
    floors = distances - pair_motions(model, start, after)
    pair = int(np.argmax(floors))
    assert floors[pair] > 0.1
    for influence, skipped in (
        (floors[pair] - 2 * FAR_SLACK, True),
        (floors[pair], False),
    ):
        limit = CollisionLimit(model, margin=0.0, influence=influence)
        # The posture at the start: v = 0 there, so that the hold measures nothing new.
        posture = PostureTask(humanoid, start, gain=1.0)
        compiled = CompiledStack(Stack(humanoid, [[posture]], limits=[limit]), "sns")
        assert np.all(compiled.step(start, DT) == 0.0)
        compiled.step(after, DT)
        matrix, bound = compiled.packed.limit_rows()
        expected = limit.inequalities(Configuration(humanoid, after), DT)
        np.testing.assert_allclose(matrix, expected[0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(bound, expected[1], rtol=1e-12, atol=1e-12)
        assert bound[pair] == INACTIVE_BOUND
        packed = compiled.packed
        first = packed.limit_float_starts[0]
        floats = packed.floats[first : first + packed.limit_float_sizes[0]]
        ints = np.array(limit.kernel_ints(humanoid), dtype=np.int64)
        measured_at = _unpack(ints, floats)[7][2]
        assert np.array_equal(measured_at[pair], start) == skipped


def closest_over_run(stack: Stack, solver: str, steps: int) -> tuple[float, bool]:
    """The closest any checked pair comes over a closed loop, and whether q kept its limits."""
    tree = stack.tree
    measure = CollisionLimit(CollisionModel(tree, humanoid_shapes()), margin=0.0, influence=1.0)
    compiled = CompiledStack(stack, solver)
    q = tree.neutral()
    closest = np.inf
    inside = True
    for _ in range(steps):
        q = tree.integrate(q, compiled.step(q, DT) * DT)
        closest = min(closest, float(np.min(measure.distances(Configuration(tree, q)))))
        inside &= bool(np.all((tree.lower - 1e-9 <= q) & (q <= tree.upper + 1e-9)))
    return closest, inside


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_hands_driven_through_each_other_stay_the_margin_apart(
    humanoid: KinematicTree, solver: str
) -> None:
    free, _ = closest_over_run(reaching_stack(humanoid, None), solver, 150)
    assert free < 0.0, "without the limit the hands' capsules must penetrate"
    model = CollisionModel(humanoid, humanoid_shapes())
    limit = CollisionLimit(model, margin=MARGIN, influence=0.15, gain=10.0)
    held, inside = closest_over_run(reaching_stack(humanoid, limit), solver, 150)
    assert held >= MARGIN - 1e-4
    assert held < MARGIN + 0.01, "the hands must be pulled to the margin"
    assert inside


def test_a_start_in_collision_names_the_pair_and_the_distance(humanoid: KinematicTree) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    limit = CollisionLimit(model, margin=MARGIN)
    at = Configuration(humanoid, humanoid.neutral())
    distances = limit.distances(at)
    closest = int(np.argmin(distances))
    first, second = limit.links[closest]
    limit.check_start(at)
    tight = CollisionLimit(model, margin=float(distances[closest]) + 0.01, influence=1.0)
    with pytest.raises(
        InvalidInputError,
        match=rf"collision: links '{first}' and '{second}' start {distances[closest]:.4g} m apart",
    ):
        tight.check_start(at)


@pytest.mark.parametrize(
    ("settings", "words"),
    [
        ({"margin": -0.01}, r"collision: margin \[m\]"),
        ({"margin": 0.05, "influence": 0.05}, r"influence \[m\]: expected a distance beyond"),
        ({"margin": 0.05, "influence": 0.01}, r"influence \[m\]: expected a distance beyond"),
        ({"gain": 0.0}, r"collision: gain \[1/s\]"),
    ],
)
def test_bad_settings_are_refused(
    humanoid: KinematicTree, settings: dict[str, Any], words: str
) -> None:
    model = CollisionModel(humanoid, humanoid_shapes())
    with pytest.raises(InvalidInputError, match=words):
        CollisionLimit(model, **settings)


def test_a_pair_of_boxes_is_refused_naming_its_links(humanoid: KinematicTree) -> None:
    shapes = dict(humanoid_shapes())
    shapes["joint12"] = (Box(np.zeros(3), np.eye(3), np.full(3, 0.05)),)
    model = CollisionModel(humanoid, shapes)
    with pytest.raises(InvalidInputError, match=r"links 'torso' and 'joint12': no distance kernel"):
        CollisionLimit(model)
    assert ("torso", "joint12") in model.pairs


def test_automatic_pairs_drop_links_overlapping_at_the_neutral_configuration(
    humanoid: KinematicTree,
) -> None:
    shapes = dict(humanoid_shapes())
    # A hand long enough to reach back through its upper arm at q = 0.
    shapes["joint7"] = (Capsule(np.array([0.0, 0.0, -0.6]), np.zeros(3), 0.05),)
    pairs = CollisionModel(humanoid, shapes).pairs
    assert ("joint3", "joint7") not in pairs
    assert ("joint3", "joint7") in CollisionModel(humanoid, humanoid_shapes()).pairs
    listed = CollisionModel(humanoid, shapes, pairs=[("joint3", "joint7")])
    assert listed.pairs == (("joint3", "joint7"),)


def test_the_file_section_adds_the_limit(tmp_path: Path) -> None:
    data = {
        "robot": {"builtin": "humanoid_tree"},
        "tasks": [[{"type": "posture", "gains": 0.1, "target": "current"}]],
        "simulation": {"time": 1},
        "collision": {"limit": {"margin": 0.03, "influence": 0.2, "gain": 4.0}},
    }
    setup = build_tree_simulation(data, "run.yaml")
    limits = [limit for limit in setup.stack.limits if isinstance(limit, CollisionLimit)]
    assert len(limits) == 1
    assert (limits[0].margin, limits[0].influence, limits[0].gain) == (0.03, 0.2, 4.0)
    assert limits[0].model is setup.collision
    without = build_tree_simulation({**data, "collision": {}}, "run.yaml")
    assert not any(isinstance(limit, CollisionLimit) for limit in without.stack.limits)
    bad = {**data, "collision": {"limit": {"margin": 0.1, "influence": 0.05}}}
    with pytest.raises(ConfigError, match=r"run.yaml: collision.limit.influence: .*beyond"):
        build_tree_simulation(bad, "run.yaml")
    close = {**data, "collision": {"limit": {"margin": 0.5, "influence": 1.0}}}
    with pytest.raises(ConfigError, match=r"run.yaml: simulation.q0: collision: links '"):
        build_tree_simulation(close, "run.yaml")
