"""The QP route, and SNS held to it as an independent oracle on single-level problems."""

from __future__ import annotations

import builtins
from typing import Any

import numpy as np
import pytest

from pyclik.control.compiled_sns import compiled_sns_solve
from pyclik.control.qp import MissingDependencyError, qp_solve
from pyclik.control.sns import sns_solve
from pyclik.errors import InvalidInputError

N = 7
ORACLE_DAMPING = 1e-10
"""δ of the oracle QP: it moves the minimum by O(δ/σ²), well inside the tolerance below."""


def random_single_level(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1000 + seed)
    m = int(rng.integers(2, 7))
    return (
        rng.normal(size=(m, N)),
        rng.normal(size=m) * rng.uniform(0.1, 3.0),
        -rng.uniform(0.05, 1.5, N),
        rng.uniform(0.05, 1.5, N),
    )


@pytest.mark.parametrize("seed", range(300))
def test_sns_single_level_equals_the_qp_oracle(seed: int) -> None:
    jacobian, velocity, lower, upper = random_single_level(seed)
    oracle = qp_solve([(jacobian, velocity)], lower, upper, damping=ORACLE_DAMPING)
    assert np.all(oracle.joint_velocity >= lower)
    assert np.all(oracle.joint_velocity <= upper)
    feasible = np.linalg.norm(jacobian @ oracle.joint_velocity - velocity) < 1e-6
    for solve in (sns_solve, compiled_sns_solve):
        result = solve([(jacobian, velocity)], lower, upper, threshold=1e-9)
        if feasible:
            assert result.task_scales[0] == 1.0
            np.testing.assert_allclose(result.joint_velocity, oracle.joint_velocity, atol=2e-5)
        else:
            assert result.task_scales[0] < 1.0
            # The scale is the largest feasible: a little more is out of reach.
            more = min(1.0, result.task_scales[0] * 1.001 + 1e-6)
            scaled = qp_solve([(jacobian, more * velocity)], lower, upper, damping=ORACLE_DAMPING)
            assert np.linalg.norm(jacobian @ scaled.joint_velocity - more * velocity) > 1e-7


def test_weighted_tasks_trade_off_by_weight() -> None:
    rng = np.random.default_rng(2)
    first = (rng.normal(size=(3, N)), rng.normal(size=3))
    second = (rng.normal(size=(3, N)), rng.normal(size=3))
    heavy = qp_solve([first, second], -0.3, 0.3, weights=[1e4, 1.0])
    light = qp_solve([first, second], -0.3, 0.3, weights=[1.0, 1e4])
    error = [np.linalg.norm(first[0] @ r.joint_velocity - first[1]) for r in (heavy, light)]
    assert error[0] < error[1]
    assert heavy.iterations >= 0


def test_unbounded_qp_is_damped_least_squares() -> None:
    rng = np.random.default_rng(4)
    jacobian, velocity = rng.normal(size=(6, N)), rng.normal(size=6)
    result = qp_solve([(jacobian, velocity)], -np.inf, np.inf, damping=1e-3)
    expected = np.linalg.solve(jacobian.T @ jacobian + 1e-3 * np.eye(N), jacobian.T @ velocity)
    np.testing.assert_allclose(result.joint_velocity, expected, atol=1e-9)


def test_missing_daqp_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def no_daqp(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "daqp":
            raise ImportError("no daqp")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_daqp)
    with pytest.raises(MissingDependencyError, match=r"pip install pyclik\[qp\]"):
        qp_solve([(np.eye(1, N), [0.0])], -1.0, 1.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"weights": [1.0, 2.0]}, "weights: expected shape \\(1,\\)"),
        ({"weights": [0.0]}, "weights: expected positive weights"),
        ({"damping": 0.0}, "damping \\(δ\\): expected a positive number"),
        ({"lower": [np.nan] * N}, "lower \\[rad/s\\]: expected numbers or ±inf, got NaN"),
    ],
)
def test_invalid_input_names_what_is_wrong(kwargs: dict[str, Any], message: str) -> None:
    args: dict[str, Any] = {"lower": -1.0, "upper": 1.0}
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=message):
        qp_solve([(np.eye(1, N), [0.0])], **args)
