"""Tests of pyclik.tuning: the search returns the best feasible candidate, seeded and checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pyclik.cli import main
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Sense
from pyclik.errors import InvalidInputError
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.paper.runs import right_arm
from pyclik.tuning import Criterion, SearchSpace, TuneResult, factory_from, tune

ARM = right_arm(HumanoidDimensions(), theta1_limited=True)
TEMPLATE = ClikController(ARM, objectives=[JointLimitAvoidance.from_chain(ARM, 1.0)])
SHORT = ellipse_trajectory(duration=2.0)


def small_search(**options: object) -> TuneResult:
    return tune(
        factory_from(TEMPLATE),
        SHORT,
        samples=60,
        rounds=2,
        baselines={"K_p2": (GAINS_KP2, DAMPING_SQ, 0.005)},
        **options,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("criterion", ["max", "rms"])
def test_best_is_the_feasible_candidate_with_the_least_error(criterion: str) -> None:
    result = small_search(criterion=criterion, max_joint_speed=2.0)
    assert result.best is not None
    assert result.best.feasible
    feasible = [c for c in result.candidates if c.feasible]
    assert result.best.score(Criterion(criterion)) == min(
        c.score(Criterion(criterion)) for c in feasible
    )
    assert result.ranked()[0] is result.best
    for candidate in result.candidates:
        respects = candidate.limit_violation_samples == 0 and candidate.max_joint_speed <= 2.0
        assert candidate.feasible == respects
    assert len(result.candidates) == 120
    assert [b.label for b in result.baselines] == ["K_p2"]


def test_search_is_reproducible_from_its_seed() -> None:
    first, second = small_search(seed=3), small_search(seed=3)
    assert [c.gains for c in first.candidates] == [c.gains for c in second.candidates]
    other = small_search(seed=4)
    assert [c.gains for c in first.candidates] != [c.gains for c in other.candidates]


def test_later_rounds_search_near_the_best() -> None:
    # The free arm with manipulability: feasibility is only the speed bound, met early.
    free = ClikController(humanoid_arm("right"), objectives=[Manipulability(1.0)])
    result = tune(factory_from(free), SHORT, samples=60, rounds=2, seed=1, max_joint_speed=5.0)
    first_round = [c for c in result.candidates[:60] if c.feasible]
    assert first_round
    late = result.candidates[60:]
    space = SearchSpace()
    span = np.log(space.position_gain[1] / space.position_gain[0])
    first_best = min(
        (c for c in result.candidates[:60] if c.feasible), key=lambda c: c.score(Criterion.MAX)
    )
    offsets = [abs(np.log(c.gains[0] / first_best.gains[0])) for c in late]
    assert max(offsets) <= 0.5 * 0.35 * span + 1e-9


def test_no_feasible_candidate_gives_no_best() -> None:
    result = small_search(max_joint_speed=1e-6)
    assert result.best is None
    assert result.ranked() == []


def test_bad_search_settings_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="samples"):
        tune(factory_from(TEMPLATE), SHORT, samples=0)
    with pytest.raises(InvalidInputError, match="criterion"):
        tune(factory_from(TEMPLATE), SHORT, criterion="median")
    with pytest.raises(InvalidInputError, match="max_joint_speed"):
        tune(factory_from(TEMPLATE), SHORT, max_joint_speed=-1.0)
    with pytest.raises(InvalidInputError, match="upper >= lower"):
        SearchSpace(beta=(1.0, 0.1))


def test_factory_replaces_gains_damping_and_beta() -> None:
    template = ClikController(ARM, solver="pinv", objectives=[Manipulability(1.0)])
    controller = factory_from(template)(np.full(6, 3.0), 0.02, 7.0)
    assert controller.solver == template.solver
    np.testing.assert_array_equal(controller.gains, np.full(6, 3.0))
    assert controller.damping_sq == 0.02
    assert controller.objectives[0].gain == 7.0
    assert controller.objectives[0].sense is Sense.MAXIMISE


def test_cli_tune_writes_plot_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["tune", "--samples", "20", "--rounds", "1", "--out", str(tmp_path)])
    assert status == 0
    assert (tmp_path / "tune.png").stat().st_size > 10_000
    lines = (tmp_path / "tune.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 + 20  # header, K_p1 and K_p2, the candidates
    out = capsys.readouterr().out
    assert "K_p2" in out
    assert "22 candidates" not in out  # baselines are not counted as candidates
    assert "20 candidates" in out
