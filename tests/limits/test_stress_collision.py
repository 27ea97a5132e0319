"""The collision stress suite at its small size: the humanoid's hands sent past each other.

And the checks can fail: arms driven through each other without the limit are caught, a
start in collision is refused with its pair, and the table's exit follows its counts.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from helpers import stress_table_counts
from pyclik.paper.humanoid import HUMANOID_BASE
from pyclik.robot.configuration import Configuration
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.hold import HOLD_TOLERANCE
from pyclik.stress_collision import (
    CHECKED_PAIRS,
    MARGIN,
    PENETRATION_TOLERANCE,
    RATE_HZ,
    CollisionDraw,
    CollisionStressReport,
    collision_humanoid,
    collision_limit,
    collision_stress_suite,
    draw_run,
    hands_stack,
    main,
    simulate_draw,
)
from pyclik.stress_stack import SOLVERS

CROSSED = CollisionDraw(
    "sns", np.zeros(14), (np.array([0.35, 0.15, -0.1]), np.array([0.35, -0.15, -0.1])), 5.0
)
"""Both hands sent straight through each other, at one height, from q = 0."""


@pytest.fixture(scope="module")
def report() -> CollisionStressReport:
    return collision_stress_suite(100, seed=0)


def test_the_model_checks_every_pair_but_an_arms_consecutive_links() -> None:
    model = collision_humanoid()
    assert model.shape_pairs.shape[0] == CHECKED_PAIRS >= 20
    assert (HUMANOID_BASE, "joint3") in model.pairs  # the upper arm against the torso
    assert ("joint3", "joint5") not in model.pairs  # upper arm and forearm share the elbow


def test_a_hundred_crossing_runs_keep_the_limits_and_report(
    report: CollisionStressReport,
) -> None:
    assert report.runs == 100
    assert set(report.by_solver) == set(SOLVERS)
    assert report.position_violations == 0
    assert report.velocity_violations == 0
    assert report.outcomes["failed step"] == 0
    assert report.outcomes["silent"] == 0
    # Both ends occur: hands that reach their targets, hands the limits hold.
    assert report.outcomes["reached"] > 0
    assert report.outcomes["held"] > 0
    assert sum(report.outcomes.values()) == report.runs


def test_a_hundred_crossing_runs_keep_every_pair_outside_the_margin(
    report: CollisionStressReport,
) -> None:
    assert report.penetrations == 0, report.failures
    assert report.closest >= MARGIN - PENETRATION_TOLERANCE


FOREARM_ON_THE_TORSO = np.array(
    [
        *(0.7786426913212445, 0.26077323922062406, -1.2309830688227572, 0.10126912171704301),
        *(-1.0635911082072733, -0.12053116000214895, -0.0666599639822377, 0.9318685215086803),
        *(-0.3643058796325232, 0.9234957478104956, -0.4445183589779052, 0.881577302541501),
        *(0.6840989240576677, -0.03405890999844513),
    ]
)
"""Seed 0, run 2901 (QP) at its step 162: the right forearm 7 µm above its margin from the
torso box, sliding along it with two joints at their speed limit, and 0.18 mm above its
margin from the left hand. The rows' first order leaves the forearm 0.8 mm inside the
box's margin at the period's end; the correction that puts it back pushes the forearm and
the hand 1 mm inside theirs, unless the hold keeps the slacks it does not correct."""


@pytest.mark.parametrize("reference", [False, True], ids=["compiled", "numpy"])
def test_the_hold_puts_the_forearm_back_without_pushing_it_into_the_hand(
    reference: bool,
) -> None:
    draw = draw_run(0, 2901)
    limit = collision_limit()
    stack = hands_stack(draw.targets, draw.gain, limit)
    tree = stack.tree
    at = Configuration(tree, FOREARM_ON_THE_TORSO)
    dt = 1.0 / RATE_HZ
    torso, hand = (limit.links.index(pair) for pair in [("joint5", "torso"), ("joint5", "joint14")])
    before = limit.end_slack(at)
    assert 0.0 < before[torso] < 1e-5
    assert 0.0 < before[hand] < 2e-4
    if reference:
        v = stack.solve(at, dt, solver=draw.solver).joint_velocity
    else:
        v = CompiledStack(stack, draw.solver).step(at.q, dt)
    assert np.max(np.abs(v) / tree.velocity_limits) == pytest.approx(1.0)
    assert float(np.min(limit.end_slack(at.integrate(v * dt)))) >= -HOLD_TOLERANCE


def test_arms_driven_through_each_other_are_caught_without_the_limit() -> None:
    free = simulate_draw(CROSSED, avoid=False)
    assert free.penetration
    assert free.closest < 0.0  # the hands' capsules pass through each other
    assert "inside the margin" in free.message
    held = simulate_draw(CROSSED)
    assert not held.penetration
    assert held.outcome == "held"
    assert held.closest == pytest.approx(MARGIN, abs=1e-4)


def test_a_start_in_collision_is_refused_with_its_pair_and_distance() -> None:
    start = np.zeros(14)
    start[1] = 0.6  # the right upper arm swung into the torso
    refused = simulate_draw(CollisionDraw("qp", start, CROSSED.targets, 5.0))
    assert refused.outcome == "refused"
    assert re.search(r"links 'joint3' and 'torso' start -0\.06\d* m apart", refused.message)


def test_the_suite_writes_its_table_and_exits_by_its_verdict(tmp_path: Path) -> None:
    code, counts = stress_table_counts(
        main, "stress_collision", r"penetrations|[a-z ]*violations|failed steps|silent", tmp_path
    )
    assert len(counts) == 5
    assert code == (1 if any(counts) else 0)
