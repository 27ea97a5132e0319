"""The collision stress suite at its small size: the humanoid's hands sent past each other.

And the checks can fail: arms driven through each other without the limit are caught, a
start in collision is refused with its pair, and the table's exit follows its counts.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from pyclik._benchmark_page import markers
from pyclik.paper.humanoid import HUMANOID_BASE
from pyclik.stress_collision import (
    CHECKED_PAIRS,
    MARGIN,
    PENETRATION_TOLERANCE,
    CollisionDraw,
    CollisionStressReport,
    collision_humanoid,
    collision_stress_suite,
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


@pytest.mark.xfail(
    strict=True,
    reason="CollisionLimit lets pairs inside the margin: here SNS's runs 28 and 50 by 1e-5 m "
    "(the period-end hold left unresolved); over 10,000 runs of seed 0, 170 runs, the "
    "deepest 3.2 mm (run 2901, QP, forearm and torso box): reported, not hidden",
)
def test_a_hundred_crossing_runs_keep_every_pair_outside_the_margin(
    report: CollisionStressReport,
) -> None:
    assert report.penetrations == 0, report.failures
    assert report.closest >= MARGIN - PENETRATION_TOLERANCE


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
    docs = tmp_path / "page.md"
    begin, end = markers("stress_collision")
    docs.write_text(f"# Page\n\n{begin}\nold\n{end}\n")
    code = main(["--runs", "4", "--docs", str(docs)])
    text = docs.read_text()
    assert "old" not in text
    assert "| runs | 4 |" in text
    assert f"Exit {code}." in text
    row = r"\| (?:penetrations|[a-z ]*violations|failed steps|silent)[^|]*\| (\d+) \|"
    counts = [int(count) for count in re.findall(row, text)]
    assert len(counts) == 5
    assert code == (1 if any(counts) else 0)
