"""The numba active-set QP: against daqp as the oracle, and against the KKT conditions alone."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import daqp
import numpy as np
import pytest

import pyclik.stack.solvers as stack_solvers
from pyclik.control.active_set_qp import (
    QpSolution,
    QpStatus,
    least_squares_qp_kernel,
    least_squares_qp_solve,
    least_squares_workspace_sizes,
    solve_qp,
)
from pyclik.control.controller import ClikController
from pyclik.control.qp import QpResult, qp_solve, weighted_qp_matrices
from pyclik.control.sns import SnsProblem
from pyclik.errors import InvalidInputError
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.runs import right_arm
from pyclik.sim.simulation import simulate
from pyclik.typing import FloatArray

DAQP_INFINITY = 1e30
DAQP_OPTIMAL = 1
DAQP_INFEASIBLE = -1
RELATIVE = 1e-9
"""Agreement asked of solutions and objectives with daqp, relative to their size."""
KKT = 1e-9
"""Residual allowed in each KKT condition, relative to the size of its terms."""


@dataclass(frozen=True)
class Problem:
    """``min ½ xᵀHx + cᵀx`` s.t. ``lower <= x <= upper``, ``G x <= h``, its first
    ``equalities`` rows with equality."""

    hessian: FloatArray
    gradient: FloatArray
    lower: FloatArray
    upper: FloatArray
    rows: FloatArray
    limits: FloatArray
    equalities: int = 0

    def solve(self, **options: Any) -> QpSolution:
        return solve_qp(
            self.hessian,
            self.gradient,
            self.lower,
            self.upper,
            self.rows,
            self.limits,
            equalities=self.equalities,
            **options,
        )

    def daqp(self) -> tuple[FloatArray, float, int, FloatArray]:
        """daqp's x, objective, exit flag and multipliers, with a tighter primal tolerance.

        Its default (1e-6) lets a constraint be violated by that much at its optimum.
        """
        lower_rows = np.full(self.limits.size, -DAQP_INFINITY)
        lower_rows[: self.equalities] = self.limits[: self.equalities]
        # daqp's sense 5: an equality row, its lower and upper bounds both h.
        sense = np.zeros(self.gradient.size + self.limits.size, dtype=np.int32)
        sense[self.gradient.size : self.gradient.size + self.equalities] = 5
        x, objective, flag, info = daqp.solve(
            self.hessian,
            self.gradient,
            self.rows,
            np.concatenate([np.minimum(self.upper, DAQP_INFINITY), self.limits]),
            np.concatenate([np.maximum(self.lower, -DAQP_INFINITY), lower_rows]),
            sense,
            primal_tol=1e-12,
        )
        return np.asarray(x), float(objective), int(flag), np.asarray(info["lam"])


def random_hessian(rng: np.random.Generator, n: int) -> FloatArray:
    """A positive definite H of condition up to about 1e4."""
    factor = rng.normal(size=(n + 2, n))
    return factor.T @ factor + rng.uniform(1e-3, 1.0) * n * np.eye(n)


def random_box(rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray]:
    """Bounds around 0, some infinite and some fixed (``lower == upper``)."""
    lower = -rng.uniform(0.05, 2.0, n)
    upper = rng.uniform(0.05, 2.0, n)
    kind = rng.uniform(size=n)
    lower[kind < 0.1] = -np.inf
    upper[(kind >= 0.1) & (kind < 0.2)] = np.inf
    fixed = (kind >= 0.2) & (kind < 0.25)
    lower[fixed] = upper[fixed] = rng.uniform(-0.5, 0.5, int(np.sum(fixed)))
    return lower, upper


def random_feasible(seed: int, n: int, m: int) -> Problem:
    """A feasible problem: its rows hold at a point inside the box, with margins up to 1.

    The point and the margins are random, so that the optimum is a non-degenerate vertex
    (unique multipliers) with probability 1; the degenerate cases have tests of their own.
    """
    rng = np.random.default_rng(seed)
    hessian = random_hessian(rng, n)
    lower, upper = random_box(rng, n)
    share = rng.uniform(0.1, 0.9, n)
    low = np.where(np.isfinite(lower), lower, upper - 2.0)
    high = np.where(np.isfinite(upper), upper, low + 2.0)
    inside = np.where(lower == upper, lower, low + share * (high - low))
    rows = rng.normal(size=(m, n))
    limits = rows @ inside + rng.uniform(0.0, 1.0, m)
    # The unconstrained minimum far enough outside for constraints to bind.
    gradient = -hessian @ rng.normal(scale=rng.uniform(0.5, 4.0), size=n)
    return Problem(hessian, gradient, lower, upper, rows, limits)


SIZES = {
    "clik 7 joints, box only": (7, 0, 300),
    "small": (3, 4, 250),
    "one row": (5, 1, 150),
    "dual arm 14 joints, 20 rows": (14, 20, 200),
    "30 × 60": (30, 60, 80),
    "60 × 200": (60, 200, 30),
}
RANDOM_SEEDS = [
    (name, n, m, seed)
    for index, (name, (n, m, count)) in enumerate(SIZES.items())
    for seed in range(1000 * index, 1000 * index + count)
]
RANDOM_CASES = [pytest.param(n, m, seed, id=f"{name}-{seed}") for name, n, m, seed in RANDOM_SEEDS]


def assert_kkt(problem: Problem, solution: QpSolution) -> None:
    """The optimality conditions of the QP at the solution, checked directly."""
    n = problem.gradient.size
    x = solution.x
    box, rows = solution.multipliers[:n], solution.multipliers[n:]
    assert solution.status is QpStatus.OPTIMAL
    size = 1.0 + np.max(np.abs(problem.hessian)) * max(1.0, np.max(np.abs(x)))
    size += np.max(np.abs(problem.gradient)) + np.max(np.abs(solution.multipliers), initial=0.0)
    stationarity = problem.hessian @ x + problem.gradient + box + problem.rows.T @ rows
    assert np.max(np.abs(stationarity)) <= KKT * size
    # Primal feasibility: the box exactly (active bounds are set on it), the rows to rounding.
    assert np.all(x >= problem.lower)
    assert np.all(x <= problem.upper)
    slack = problem.limits - problem.rows @ x
    row_size = 1.0 + np.abs(problem.limits) + np.abs(problem.rows) @ np.abs(x)
    assert np.all(slack >= -KKT * row_size)
    # The equality rows hold both ways, with multipliers of either sign.
    p = problem.equalities
    assert np.all(np.abs(slack[:p]) <= KKT * row_size[:p])
    # Dual feasibility and complementarity, and the active set says where each binds.
    assert np.all(rows[p:] >= 0.0)
    assert np.all(rows[p:] * np.maximum(slack[p:], 0.0) <= KKT * row_size[p:] * (1.0 + rows[p:]))
    code = solution.active
    assert np.all(code[:n][box > 0.0] == 1)
    assert np.all(code[:n][box < 0.0] == -1)
    assert np.all(x[code[:n] == 1] == problem.upper[code[:n] == 1])
    assert np.all(x[code[:n] == -1] == problem.lower[code[:n] == -1])
    assert np.all(box[code[:n] == 0] == 0.0)
    assert np.all(rows[code[n:] == 0] == 0.0)
    assert np.all(np.abs(slack[code[n:] == 1]) <= KKT * row_size[code[n:] == 1])


def assert_same_as_daqp(problem: Problem, solution: QpSolution, multipliers: bool = True) -> None:
    """Solution and objective as daqp's to :data:`RELATIVE`; multipliers too, if unique."""
    x, objective, flag, lam = problem.daqp()
    assert flag == DAQP_OPTIMAL
    np.testing.assert_allclose(solution.x, x, rtol=0.0, atol=RELATIVE * max(1.0, np.max(np.abs(x))))
    assert abs(solution.objective - objective) <= RELATIVE * max(1.0, abs(objective))
    if multipliers:
        scale = max(1.0, np.max(np.abs(lam), initial=0.0))
        np.testing.assert_allclose(solution.multipliers, lam, rtol=0.0, atol=1e3 * RELATIVE * scale)


@pytest.mark.parametrize(("n", "m", "seed"), RANDOM_CASES)
def test_random_feasible_problems_match_daqp_and_the_kkt_conditions(
    n: int, m: int, seed: int
) -> None:
    problem = random_feasible(seed, n, m)
    solution = problem.solve()
    assert_kkt(problem, solution)
    assert_same_as_daqp(problem, solution)


def test_the_random_problems_bind_constraints() -> None:
    """The random set exercises the method: most solutions have bounds and rows active."""
    bounds_active = rows_active = 0
    sample = RANDOM_SEEDS[::10]
    for _, n, m, seed in sample:
        solution = random_feasible(seed, n, m).solve()
        bounds_active += bool(np.any(solution.active[:n] != 0))
        rows_active += bool(np.any(solution.active[n:] != 0))
    assert bounds_active >= 0.8 * len(sample)
    assert rows_active >= 0.4 * len(sample)


def contradictory_rows(rng: np.random.Generator, n: int) -> Problem:
    """``g x <= −1`` and ``g x >= 1``."""
    g = rng.normal(size=n)
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -np.inf),
        np.full(n, np.inf),
        np.array([g, -g]),
        np.array([-1.0, -1.0]),
    )


def rows_outside_the_box(rng: np.random.Generator, n: int) -> Problem:
    """A row whose half-space misses the box: ``aᵀx <= min over the box of aᵀx − ½``."""
    lower, upper = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    a = rng.normal(size=n)
    lowest = np.sum(np.where(a > 0.0, a * lower, a * upper))
    rows = np.vstack([rng.normal(size=(2, n)), a])
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        lower,
        upper,
        rows,
        np.array([10.0, 10.0, lowest - 0.5]),
    )


def empty_triangle(rng: np.random.Generator, n: int) -> Problem:
    """Three rows whose positive combination is 0 with a negative combination of h."""
    a1, a2 = rng.normal(size=n), rng.normal(size=n)
    weights = rng.uniform(0.5, 2.0, 3)
    a3 = -(weights[0] * a1 + weights[1] * a2) / weights[2]
    limits = rng.uniform(0.0, 1.0, 3)
    limits[2] = -(weights[0] * limits[0] + weights[1] * limits[1]) / weights[2] - 0.3
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -5.0),
        np.full(n, 5.0),
        np.array([a1, a2, a3]),
        limits,
    )


def fixed_against_a_row(rng: np.random.Generator, n: int) -> Problem:
    """Every variable fixed at 0.5 and a row ``Σx <= 0``."""
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, 0.5),
        np.full(n, 0.5),
        np.ones((1, n)),
        np.zeros(1),
    )


def zero_row(rng: np.random.Generator, n: int) -> Problem:
    """A row ``0 x <= −1``."""
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -1.0),
        np.full(n, 1.0),
        np.vstack([rng.normal(size=(1, n)), np.zeros((1, n))]),
        np.array([1.0, -1.0]),
    )


INFEASIBLE = [
    contradictory_rows,
    rows_outside_the_box,
    empty_triangle,
    fixed_against_a_row,
    zero_row,
]


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("make", INFEASIBLE, ids=lambda make: make.__name__)
def test_infeasible_problems_are_reported_as_daqp_reports_them(
    make: Callable[[np.random.Generator, int], Problem], seed: int
) -> None:
    rng = np.random.default_rng(seed)
    problem = make(rng, int(rng.integers(2, 15)))
    assert problem.solve().status is QpStatus.INFEASIBLE
    assert problem.daqp()[2] == DAQP_INFEASIBLE


def vertex_problem(seed: int, n: int = 6) -> Problem:
    """A minimum far beyond the upper corner of a unit box."""
    rng = np.random.default_rng(seed)
    hessian = np.diag(rng.uniform(0.5, 2.0, n))
    return Problem(
        hessian, -100.0 * np.ones(n), -np.ones(n), np.ones(n), np.zeros((0, n)), np.zeros(0)
    )


def with_rows(problem: Problem, rows: Any, limits: Any) -> Problem:
    return replace(problem, rows=np.asarray(rows, dtype=float), limits=np.asarray(limits, float))


def degenerate_cases() -> list[Any]:
    """(name, problem, whether the multipliers are unique)."""
    base = random_feasible(7, 8, 6)
    n = 8
    corner = vertex_problem(3)
    cases: list[tuple[str, Problem, bool]] = [
        (
            "duplicated rows",
            with_rows(base, np.vstack([base.rows] * 2), np.tile(base.limits, 2)),
            False,
        ),
        (
            "scaled copies of rows",
            with_rows(
                base,
                np.vstack([base.rows, 3.0 * base.rows]),
                np.concatenate([base.limits, 3.0 * base.limits]),
            ),
            False,
        ),
        (
            "rows repeating the finite bounds",
            with_rows(
                base,
                np.eye(n)[np.isfinite(base.upper)],
                base.upper[np.isfinite(base.upper)],
            ),
            False,
        ),
        (
            "some lower == upper",
            replace(
                base,
                lower=np.where(np.arange(n) < 3, 0.2, base.lower),
                upper=np.where(np.arange(n) < 3, 0.2, base.upper),
            ),
            True,
        ),
        (
            "all lower == upper",
            replace(
                base,
                lower=np.full(n, 0.1),
                upper=np.full(n, 0.1),
                rows=np.zeros((0, n)),
                limits=np.zeros(0),
            ),
            True,
        ),
        ("all bounds active", corner, True),
        (
            "a row through the active corner",
            with_rows(corner, np.ones((1, 6)), [6.0]),
            False,
        ),
        (
            "unconstrained optimum inside",
            replace(
                base,
                lower=np.full(n, -1e3),
                upper=np.full(n, 1e3),
                rows=np.zeros((0, n)),
                limits=np.zeros(0),
            ),
            True,
        ),
        ("m = 0", replace(base, rows=np.zeros((0, n)), limits=np.zeros(0)), True),
        (
            "no bounds at all",
            replace(base, lower=np.full(n, -np.inf), upper=np.full(n, np.inf)),
            True,
        ),
        ("lower bounds only", replace(base, upper=np.full(n, np.inf)), True),
        (
            "one variable",
            Problem(
                np.array([[2.0]]),
                np.array([-4.0]),
                np.array([-1.0]),
                np.array([1.0]),
                np.zeros((0, 1)),
                np.zeros(0),
            ),
            True,
        ),
    ]
    return [pytest.param(problem, unique, id=name) for name, problem, unique in cases]


@pytest.mark.parametrize(("problem", "unique"), degenerate_cases())
def test_degenerate_problems_match_daqp_and_the_kkt_conditions(
    problem: Problem, unique: bool
) -> None:
    solution = problem.solve()
    assert_kkt(problem, solution)
    assert_same_as_daqp(problem, solution, multipliers=unique)


# A QP step of the stress suite of stacks (seed 0, run 9051, step 38: the humanoid, weights
# beside δ = 1e-9, κ(H) ≈ 3e9), without its three joints that no task moves. The joints
# STRESS_PINNED start outside their position limits and are pinned (lower == upper); the
# others have symmetric bounds ±STRESS_BOUND.
STRESS_HESSIAN = np.array(
    [
        [
            0.3094743072152757,
            4.163336342344337e-17,
            0.30947424061015183,
            0.00018381319019092346,
            0.12273896911359758,
            0.004801151037331031,
            -0.3094743052152757,
            -1.5612511283791264e-17,
            -0.15321222988878336,
            -0.009698253877339112,
            -0.27383638897738966,
        ],
        [
            4.163336342344337e-17,
            5.5419187691934155,
            3.469446951953614e-17,
            0.12185917548271875,
            0.2611141766812764,
            -0.12382126407303495,
            -4.163336342344337e-17,
            0.2889783247486964,
            0.09622653929837538,
            -0.29076790986088935,
            -0.041026375158339894,
        ],
        [
            0.30947424061015183,
            3.469446951953614e-17,
            0.30947430721527563,
            1.3877787807814457e-17,
            0.12281126912418218,
            0.004984388685044638,
            -0.30947424061015183,
            -7.156248249020648e-05,
            -0.15304996196976545,
            -0.009630070148428902,
            -0.2739256433498581,
        ],
        [
            0.00018381319019092346,
            0.12185917548271875,
            1.3877787807814457e-17,
            5.5419187691934155,
            -4.163336342344337e-17,
            -0.30942665961883575,
            -0.00018381319019092346,
            0.21559269268526135,
            -0.19299583474169885,
            -0.2114936630539239,
            0.1107364089250179,
        ],
        [
            0.12273896911359758,
            0.2611141766812764,
            0.12281126912418218,
            -4.163336342344337e-17,
            0.3094743072152755,
            9.71445146547012e-17,
            -0.12273896911359758,
            0.20376379602981093,
            0.11123678836317508,
            -0.21101250005791244,
            -0.19321245017066732,
        ],
        [
            0.004801151037331031,
            -0.12382126407303495,
            0.004984388685044638,
            -0.30942665961883575,
            9.71445146547012e-17,
            0.3094743072152756,
            -0.004801151037331031,
            -0.21710665019164646,
            0.18919649034459565,
            0.21287778048772268,
            -0.11449011104846543,
        ],
        [
            -0.3094743052152757,
            -4.163336342344337e-17,
            -0.30947424061015183,
            -0.00018381319019092346,
            -0.12273896911359758,
            -0.004801151037331031,
            5.541918769193416,
            1.5612511283791264e-17,
            0.15321222988878336,
            0.009698253877339112,
            0.27383638897738966,
        ],
        [
            -1.5612511283791264e-17,
            0.2889783247486964,
            -7.156248249020648e-05,
            0.21559269268526135,
            0.20376379602981093,
            -0.21710665019164646,
            1.5612511283791264e-17,
            0.3094743072152755,
            4.6674903525500966e-17,
            -0.3092729408753966,
            0.011155511596401376,
        ],
        [
            -0.15321222988878336,
            0.09622653929837538,
            -0.15304996196976545,
            -0.19299583474169885,
            0.11123678836317508,
            0.18919649034459565,
            0.15321222988878336,
            4.6674903525500966e-17,
            0.3094743072152757,
            -2.6274391721521032e-17,
            0.010673054773714274,
        ],
        [
            -0.009698253877339112,
            -0.29076790986088935,
            -0.009630070148428902,
            -0.2114936630539239,
            -0.21101250005791244,
            0.21287778048772268,
            0.009698253877339112,
            -0.3092729408753966,
            -2.6274391721521032e-17,
            5.5419187691934155,
            5.4068166451774177e-17,
        ],
        [
            -0.27383638897738966,
            -0.041026375158339894,
            -0.2739256433498581,
            0.1107364089250179,
            -0.19321245017066732,
            -0.11449011104846543,
            0.27383638897738966,
            0.011155511596401376,
            0.010673054773714274,
            5.4068166451774177e-17,
            0.3094743072152758,
        ],
    ]
)
STRESS_GRADIENT = np.array(
    [
        -366.75068534204195,
        90.16647689486446,
        -366.71491895062877,
        -124.17878936533938,
        -28.1230039546204,
        -1.2423313067013595,
        236.33832978746284,
        87.97691869764799,
        262.25761990594776,
        -127.55118526838469,
        284.55143028524776,
    ]
)
STRESS_BOUND = np.array(
    [
        0.21029544831360505,
        0.20915332381822052,
        2.6867454072272747,
        1.8992698132436485,
        0.3306232416162655,
        4.881338603748506,
        0.4615537247684914,
        1.0837725224579695,
        0.20249204341492505,
        1.7580275777394323,
        0.5041354927056442,
    ]
)
STRESS_PINNED = [0, 1, 3, 7, 9]


def stress_step_problem() -> Problem:
    """The QP of :data:`STRESS_HESSIAN`, its box ``±STRESS_BOUND`` with the pinned variables."""
    lower = -STRESS_BOUND.copy()
    lower[STRESS_PINNED] = STRESS_BOUND[STRESS_PINNED]
    n = STRESS_GRADIENT.size
    return Problem(
        STRESS_HESSIAN, STRESS_GRADIENT, lower, STRESS_BOUND, np.zeros((0, n)), np.zeros(0)
    )


def test_the_stress_suite_s_pinned_joints_are_solved_as_daqp_solves_them() -> None:
    """Rounding puts a pinned variable a little past its upper bound, which is no violation.

    Its lower bound is active as the equality, so the upper one cannot be violated at the
    restricted minimum: the solver must not take it for a constraint that no step meets.
    """
    problem = stress_step_problem()
    assert np.all(problem.lower[STRESS_PINNED] == problem.upper[STRESS_PINNED])
    for active in (None, problem.solve().active):
        solution = problem.solve(active=active)
        assert_kkt(problem, solution)
        assert_same_as_daqp(problem, solution, multipliers=False)


def degenerate_box(seed: int) -> Problem:
    """A weighted-task QP in a degenerate box, with rows of G some of them duplicated.

    ``H = 2 (JᵀJ + δ I)`` with fewer task rows than variables, weights up to 1e4 and the
    stress suite's δ = 1e-9: κ(H) from about 1e9 to 1e14.

    The box pins some variables (``lower == upper``), puts the bounds of others within a
    few roundings of each other, leaves some unbounded on one side or both; the rows hold
    at a point inside the box, some with no margin. The desired velocities are large, so
    that most bounds bind, as those of joints outside their limits in the stress suite.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.choice([7, 11, 14]))
    tasks = int(rng.integers(1, n))
    jacobian = rng.normal(size=(tasks, n)) * np.sqrt(log_uniform(rng, 0.1, 1e4, tasks))[:, None]
    hessian = 2.0 * (jacobian.T @ jacobian + 1e-9 * np.eye(n))
    gradient = -2.0 * jacobian.T @ rng.normal(scale=rng.uniform(1.0, 3000.0), size=tasks)
    upper = log_uniform(rng, 1e-2, 5.0, n)
    lower = -upper.copy()
    kind = rng.integers(0, 8, n)
    pinned = kind >= 5
    lower[pinned] = upper[pinned] = rng.uniform(-5.0, 5.0, int(np.sum(pinned)))
    close = kind == 1
    base = rng.uniform(-5.0, 5.0, int(np.sum(close)))
    lower[close] = base
    upper[close] = base + np.abs(base) * np.finfo(float).eps * rng.integers(1, 8, base.size)
    lower[kind == 2] = -np.inf
    upper[kind == 3] = np.inf
    lower[kind == 4], upper[kind == 4] = -np.inf, np.inf
    m = int(rng.integers(0, 4))
    rows = rng.normal(size=(m, n))
    inside = np.where(np.isfinite(lower), lower, np.minimum(upper, 0.0) - 1.0)
    inside = np.where(np.isfinite(upper), (inside + upper) / 2.0, inside + 1.0)
    limits = rows @ inside + rng.uniform(0.0, 1.0, m) * (rng.random(m) < 0.5)
    twice = rng.integers(0, m + 1)
    rows, limits = np.vstack([rows, rows[:twice]]), np.concatenate([limits, limits[:twice]])
    return Problem(hessian, gradient, lower, upper, rows, limits)


def log_uniform(rng: np.random.Generator, low: float, high: float, size: int) -> FloatArray:
    """``size`` values spread evenly in log between ``low`` and ``high``."""
    return np.exp(rng.uniform(np.log(low), np.log(high), size))


@pytest.mark.parametrize("seed", range(1000))
def test_degenerate_boxes_are_solved_as_daqp_solves_them(seed: int) -> None:
    """Each is feasible, so optimal; where daqp finds the optimum, the same one.

    "The same" in the metric the QP fixes x in: ``½ dxᵀ H dx``, by which the objective
    rises from the minimum (the Lagrangian's, so also at a point that violates a
    constraint by daqp's tolerance), within :data:`RELATIVE` of the objective. Along
    directions of almost no curvature (κ(H) up to 1e14 here) x is fixed no better, and
    the two may differ there by far more than rounding.

    daqp calls a few of these problems infeasible or cycles (bounds a rounding apart, rows
    twice); the KKT conditions alone judge those.
    """
    problem = degenerate_box(seed)
    solution = problem.solve()
    assert_kkt(problem, solution)
    x, _, flag, _ = problem.daqp()
    if flag != DAQP_OPTIMAL:
        return
    apart = solution.x - x
    scale = max(1.0, abs(solution.objective))
    assert 0.5 * apart @ problem.hessian @ apart <= RELATIVE * scale


def test_an_inner_optimum_takes_no_step() -> None:
    problem = random_feasible(11, 8, 0)
    problem = replace(problem, lower=np.full(8, -1e3), upper=np.full(8, 1e3))
    solution = problem.solve()
    np.testing.assert_allclose(
        solution.x, -np.linalg.solve(problem.hessian, problem.gradient), rtol=1e-12
    )
    assert solution.iterations == 0
    assert not np.any(solution.active)
    assert not np.any(solution.multipliers)


def test_every_bound_active_lands_on_the_corner() -> None:
    solution = vertex_problem(5).solve()
    np.testing.assert_array_equal(solution.x, np.ones(6))
    np.testing.assert_array_equal(solution.active, np.ones(6))
    assert np.all(solution.multipliers > 0.0)


WARM_CASES = [
    pytest.param(n, m, seed, id=f"{name}-{seed}")
    for name, n, m, seed in RANDOM_SEEDS
    if seed % 10 == 0
]


@pytest.mark.parametrize(("n", "m", "seed"), WARM_CASES)
def test_a_warm_start_gives_the_same_answer(n: int, m: int, seed: int) -> None:
    problem = random_feasible(seed, n, m)
    cold = problem.solve()
    # From the optimal active set: no step at all.
    again = problem.solve(active=cold.active)
    np.testing.assert_allclose(
        again.x, cold.x, rtol=0.0, atol=1e-12 * max(1.0, np.max(np.abs(cold.x)))
    )
    np.testing.assert_array_equal(again.active, cold.active)
    assert again.iterations == 0
    # From a wrong active set, and for a nearby problem from this one's: the cold answer.
    rng = np.random.default_rng(seed)
    wrong = rng.integers(-1, 2, n + m)
    wrong[n:] = np.abs(wrong[n:])
    nearby = replace(problem, gradient=problem.gradient + rng.normal(scale=1e-2, size=n))
    for warm, start in ((problem, wrong), (nearby, cold.active)):
        solution = warm.solve(active=start)
        assert_kkt(warm, solution)
        reference = warm.solve()
        np.testing.assert_allclose(
            solution.x, reference.x, rtol=0.0, atol=RELATIVE * max(1.0, np.max(np.abs(reference.x)))
        )


def test_a_warm_start_skips_infinite_bounds_and_dependent_rows() -> None:
    base = random_feasible(21, 6, 3)
    problem = replace(
        base,
        lower=np.full(6, -np.inf),
        rows=np.vstack([base.rows, base.rows]),
        limits=np.tile(base.limits, 2),
    )
    cold = problem.solve()
    start = np.concatenate([np.full(6, -1), np.ones(6)]).astype(np.int64)
    warm = problem.solve(active=start)
    assert_kkt(problem, warm)
    np.testing.assert_allclose(warm.x, cold.x, rtol=0.0, atol=1e-9)


def test_the_iteration_limit_is_reported() -> None:
    problem = random_feasible(1000 * 3 + 1, 14, 20)
    needed = problem.solve().iterations
    assert needed >= 3
    assert problem.solve(max_iterations=needed).status is QpStatus.OPTIMAL
    assert problem.solve(max_iterations=needed - 1).status is QpStatus.ITERATION_LIMIT


GOOD: dict[str, Any] = {
    "hessian": np.eye(3),
    "gradient": np.ones(3),
    "lower": -1.0,
    "upper": 1.0,
    "rows": np.ones((1, 3)),
    "limits": np.ones(1),
}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"hessian": np.eye(3)[:2]}, r"H: expected a non-empty square matrix, got shape \(2, 3\)"),
        ({"hessian": np.zeros((0, 0))}, "H: expected a non-empty square matrix"),
        ({"hessian": np.diag([1.0, np.nan, 1.0])}, "H: expected finite values"),
        ({"hessian": "eye"}, "H: expected numbers"),
        ({"hessian": np.triu(np.ones((3, 3)))}, "H: expected a symmetric matrix"),
        ({"hessian": np.diag([1.0, -1.0, 1.0])}, "H: expected a positive definite matrix"),
        ({"gradient": np.ones(4)}, r"c: expected shape \(3,\), got shape \(4,\)"),
        ({"gradient": [1.0, np.inf, 0.0]}, "c: expected finite values"),
        ({"lower": [0.0, np.nan, 0.0]}, "lower: expected numbers or ±inf, got NaN at index 1"),
        ({"upper": np.ones(2)}, r"upper: expected shape \(3,\)"),
        ({"lower": 2.0}, "lower, upper: expected lower <= upper, got 2.0 > 1.0 at index 0"),
        ({"rows": np.ones((1, 2))}, r"G: expected shape \(any, 3\), got shape \(1, 2\)"),
        ({"rows": None}, "G, h: expected both or neither"),
        ({"limits": None}, "G, h: expected both or neither"),
        ({"limits": np.ones(2)}, r"h: expected shape \(1,\), got shape \(2,\)"),
        ({"limits": [np.inf]}, "h: expected finite values"),
        ({"active": np.zeros(3, dtype=int)}, r"active: expected 4 integer codes"),
        ({"active": np.zeros(4)}, r"active: expected 4 integer codes .* dtype float64"),
        (
            {"active": [0, 2, 0, 0]},
            "active: expected −1, 0 or \\+1 for a bound .* got 2 at index 1",
        ),
        ({"active": [0, 0, 0, -1]}, "active: .* 0 or \\+1 for a row, got -1 at index 3"),
        ({"max_iterations": 0}, "max_iterations: expected at least 1, got 0"),
        ({"max_iterations": 2.5}, "max_iterations: expected an integer, got 2.5"),
        ({"max_iterations": True}, "max_iterations: expected an integer, got True"),
    ],
)
def test_bad_input_names_the_argument(change: dict[str, Any], message: str) -> None:
    arguments = {**GOOD, **change}
    with pytest.raises(InvalidInputError, match=message):
        solve_qp(
            arguments.pop("hessian"),
            arguments.pop("gradient"),
            arguments.pop("lower"),
            arguments.pop("upper"),
            arguments.pop("rows"),
            arguments.pop("limits"),
            **arguments,
        )


N = 7


def random_tasks(seed: int) -> tuple[list[tuple[FloatArray, FloatArray]], FloatArray, FloatArray]:
    """One or two random tasks of a 7-joint arm and a box around 0, as the CLIK's."""
    rng = np.random.default_rng(5000 + seed)
    tasks = [
        (rng.normal(size=(rows, N)), rng.normal(size=rows) * rng.uniform(0.1, 3.0))
        for rows in rng.integers(1, 7, size=int(rng.integers(1, 3)))
    ]
    return tasks, -rng.uniform(0.05, 1.5, N), rng.uniform(0.05, 1.5, N)


def assert_same_result(result: QpResult, oracle: QpResult, tolerance: float = 1e-9) -> None:
    np.testing.assert_allclose(
        result.joint_velocity, oracle.joint_velocity, rtol=0.0, atol=tolerance
    )
    assert abs(result.cost - oracle.cost) <= RELATIVE * max(1.0, oracle.cost)


def conditioned_tolerance(tasks: Any, weights: Any, damping: float) -> float:
    """How close two solutions of the weighted QP can be asked to be: ``4 κ(H) ε``.

    Either is accurate to about ``κ(H) ε_machine`` relative, H being formed from the tasks
    (``JᵀJ`` squares their condition); not below :data:`RELATIVE`.
    """
    problem = SnsProblem.check(tasks, -np.inf, np.inf, None, 1.0, 0.0)
    hessian, _ = weighted_qp_matrices(
        problem, np.ones(len(tasks)) if weights is None else weights, damping
    )
    return max(RELATIVE, 4.0 * np.finfo(float).eps * float(np.linalg.cond(hessian)))


@pytest.mark.parametrize("seed", range(100))
def test_the_least_squares_front_gives_qp_solve_s_answer(seed: int) -> None:
    tasks, lower, upper = random_tasks(seed)
    for weights, damping in ((np.geomspace(1e4, 1.0, len(tasks)), 1e-3), (None, 1e-3)):
        result = least_squares_qp_solve(tasks, lower, upper, weights=weights, damping=damping)
        oracle = qp_solve(tasks, lower, upper, weights=weights, damping=damping)
        tolerance = conditioned_tolerance(tasks, weights, damping)
        assert_same_result(
            result, oracle, tolerance * max(1.0, np.max(np.abs(oracle.joint_velocity)))
        )


@pytest.mark.parametrize("seed", range(100))
def test_the_worst_conditioned_weighted_problems_meet_the_kkt_conditions(seed: int) -> None:
    """Weight 1e4 beside δ = 1e-9: κ(H) up to 1e14, where daqp calls some infeasible.

    The QP as formed determines x only to about 1e-3 along the null space of the tasks
    there (daqp's proximal points and this solver's differ by as much where daqp solves);
    the optimality conditions, which do not depend on that, hold.
    """
    tasks, lower, upper = random_tasks(seed)
    problem = SnsProblem.check(tasks, lower, upper, None, 1.0, 0.0)
    weights = np.geomspace(1e4, 1.0, len(tasks))
    hessian, gradient = weighted_qp_matrices(problem, weights, 1e-9)
    qp = Problem(hessian, gradient, lower, upper, np.zeros((0, N)), np.zeros(0))
    assert_kkt(qp, qp.solve())


def controller_problems() -> list[tuple[Any, ...]]:
    """The (tasks, lower, upper, weights, damping) of every QP step of the paper's Set 2."""
    recorded: list[tuple[Any, ...]] = []

    def recording(tasks: Any, lower: Any, upper: Any, **options: Any) -> QpResult:
        result = qp_solve(tasks, lower, upper, **options)
        recorded.append((tasks, lower, upper, options["weights"], options["damping"], result))
        return result

    chain = right_arm(HumanoidDimensions(), theta1_limited=True).with_limits(
        velocity_limits=np.ones(7)
    )
    controller = ClikController(
        chain,
        solver="qp",
        gains=parameters.GAINS_KP2,
        priorities=("position", "orientation"),
        task_weights=(1e4, 1.0),
    )
    with pytest.MonkeyPatch.context() as patch:
        # The controller's step is the stack's, whose QP is qp_solve.
        patch.setattr(stack_solvers, "qp_solve", recording)
        simulate(controller, parameters.ellipse_trajectory())
    return recorded


def test_the_least_squares_front_solves_the_controller_s_problems_as_daqp() -> None:
    problems = controller_problems()
    assert len(problems) >= 1000
    saturated = 0
    n = 7
    float_size, int_size = least_squares_workspace_sizes(n)
    work, indices = np.empty(float_size), np.empty(int_size, dtype=np.int64)
    active = np.zeros(n, dtype=np.int64)
    velocity = np.empty(n)
    for tasks, lower, upper, weights, damping, oracle in problems:
        assert_same_result(
            least_squares_qp_solve(tasks, lower, upper, weights=weights, damping=damping), oracle
        )
        # The kernel as a control loop calls it: warm from the previous step's active set.
        checked = SnsProblem.check(tasks, lower, upper, None, 1.0, 0.0)
        status, _, cost = least_squares_qp_kernel(
            checked.jacobians,
            checked.velocities,
            checked.level_ends,
            np.asarray(weights, dtype=float),
            damping,
            checked.lower,
            checked.upper,
            True,
            1000,
            velocity,
            active,
            work,
            indices,
        )
        assert status == QpStatus.OPTIMAL
        assert_same_result(QpResult(velocity.copy(), cost, 0), oracle)
        saturated += bool(np.any(active))
    # The run does press on the box.
    assert saturated >= 50


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"weights": [1.0, 2.0]}, "weights: expected shape \\(1,\\)"),
        ({"weights": [0.0]}, "weights: expected positive weights"),
        ({"damping": 0.0}, "damping \\(δ\\): expected a positive number"),
        ({"lower": [np.nan] * N}, "lower \\[rad/s\\]: expected numbers or ±inf, got NaN"),
    ],
)
def test_the_least_squares_front_refuses_what_qp_solve_refuses(
    kwargs: dict[str, Any], message: str
) -> None:
    arguments: dict[str, Any] = {"lower": -1.0, "upper": 1.0, **kwargs}
    for solve in (least_squares_qp_solve, qp_solve):
        with pytest.raises(InvalidInputError, match=message):
            solve([(np.eye(1, N), [0.0])], **arguments)


def random_with_equalities(seed: int, n: int, m: int, p: int, box: bool) -> Problem:
    """:func:`random_feasible` with its first ``p`` rows met with equality at the inner point.

    Without ``box`` the bounds are infinite; ``m`` counts the equality rows too.
    """
    problem = random_feasible(seed, n, m)
    rng = np.random.default_rng(seed + 1)
    lower, upper = problem.lower, problem.upper
    if not box:
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    low = np.where(np.isfinite(lower), lower, -1.0)
    high = np.where(np.isfinite(upper), upper, 1.0)
    inside = np.where(lower == upper, lower, low + rng.uniform(0.1, 0.9, n) * (high - low))
    limits = problem.rows @ inside + np.where(np.arange(m) < p, 0.0, rng.uniform(0.0, 1.0, m))
    return replace(problem, lower=lower, upper=upper, limits=limits, equalities=p)


EQUALITY_SIZES = {
    "equalities only": (8, 3, 3, False, 250),
    "equalities and rows": (10, 9, 4, False, 250),
    "equalities in a box": (12, 5, 5, True, 250),
    "whole body 38, 12 equalities, box and rows": (38, 16, 12, True, 250),
}
EQUALITY_SEEDS = [
    (name, n, m, p, box, seed)
    for index, (name, (n, m, p, box, count)) in enumerate(EQUALITY_SIZES.items())
    for seed in range(5000 + 1000 * index, 5000 + 1000 * index + count)
]
EQUALITY_CASES = [
    pytest.param(n, m, p, box, seed, id=f"{name}-{seed}")
    for name, n, m, p, box, seed in EQUALITY_SEEDS
]


@pytest.mark.parametrize(("n", "m", "p", "box", "seed"), EQUALITY_CASES)
def test_equality_rows_match_daqp_and_the_kkt_conditions(
    n: int, m: int, p: int, box: bool, seed: int
) -> None:
    problem = random_with_equalities(seed, n, m, p, box)
    solution = problem.solve()
    assert_kkt(problem, solution)
    assert_same_as_daqp(problem, solution)
    # A warm start from the optimum takes no step and keeps it.
    again = problem.solve(active=solution.active)
    assert again.iterations == 0
    np.testing.assert_allclose(again.x, solution.x, rtol=0.0, atol=1e-10)


def test_the_equality_rows_bind_with_multipliers_of_both_signs() -> None:
    """The random set exercises equalities: their multipliers are not all of one sign."""
    signs = set()
    for _, n, m, p, box, seed in EQUALITY_SEEDS[::25]:
        multipliers = random_with_equalities(seed, n, m, p, box).solve().multipliers[n : n + p]
        signs.update(np.sign(multipliers).tolist())
    assert {-1.0, 1.0} <= signs


def test_dependent_equality_rows_that_agree_are_met() -> None:
    problem = random_with_equalities(77, 6, 3, 2, True)
    twice = replace(
        problem,
        rows=np.vstack([problem.rows[:2], 2.0 * problem.rows[:1], problem.rows[2:]]),
        limits=np.concatenate([problem.limits[:2], 2.0 * problem.limits[:1], problem.limits[2:]]),
        equalities=3,
    )
    solution = twice.solve()
    assert solution.status is QpStatus.OPTIMAL
    np.testing.assert_allclose(solution.x, problem.solve().x, rtol=0.0, atol=1e-10)


def contradictory_equalities(rng: np.random.Generator, n: int) -> Problem:
    """``g x = 1`` and ``2 g x = −2``: dependent rows that disagree."""
    g = rng.normal(size=n)
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -np.inf),
        np.full(n, np.inf),
        np.array([g, 2.0 * g]),
        np.array([1.0, -2.0]),
        equalities=2,
    )


def equality_outside_the_box(rng: np.random.Generator, n: int) -> Problem:
    """``aᵀx = max over the box of aᵀx + ½``."""
    lower, upper = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    a = rng.normal(size=n)
    highest = np.sum(np.where(a > 0.0, a * upper, a * lower))
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        lower,
        upper,
        a[None, :],
        np.array([highest + 0.5]),
        equalities=1,
    )


def equality_against_a_row(rng: np.random.Generator, n: int) -> Problem:
    """``gᵀx = 1`` and ``gᵀx + hᵀx <= −1`` with ``hᵀx = 0``: the row cannot hold."""
    g = rng.normal(size=n)
    h = rng.normal(size=n)
    h -= (h @ g) / (g @ g) * g
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -np.inf),
        np.full(n, np.inf),
        np.array([g, h, g]),
        np.array([1.0, 0.0, -1.0]),
        equalities=2,
    )


def too_many_equalities(rng: np.random.Generator, n: int) -> Problem:
    """n + 1 random equality rows: the last depends on the first n, with an h they miss."""
    rows = rng.normal(size=(n + 1, n))
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -np.inf),
        np.full(n, np.inf),
        rows,
        rng.normal(size=n + 1),
        equalities=n + 1,
    )


def zero_equality(rng: np.random.Generator, n: int) -> Problem:
    """``0 x = 1``."""
    return Problem(
        random_hessian(rng, n),
        rng.normal(size=n),
        np.full(n, -1.0),
        np.full(n, 1.0),
        np.zeros((1, n)),
        np.ones(1),
        equalities=1,
    )


INFEASIBLE_EQUALITIES = [
    contradictory_equalities,
    equality_outside_the_box,
    equality_against_a_row,
    too_many_equalities,
    zero_equality,
]


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("make", INFEASIBLE_EQUALITIES, ids=lambda make: make.__name__)
def test_infeasible_equalities_are_reported_infeasible(
    make: Callable[[np.random.Generator, int], Problem], seed: int
) -> None:
    rng = np.random.default_rng(seed)
    problem = make(rng, int(rng.integers(2, 15)))
    assert problem.solve().status is QpStatus.INFEASIBLE


@pytest.mark.parametrize("equalities", [-1, 2, 1.0, True])
def test_an_equality_count_outside_the_rows_is_refused(equalities: Any) -> None:
    with pytest.raises(InvalidInputError, match=r"equalities: expected an integer count .* 0 … 1"):
        solve_qp(
            np.eye(3), np.ones(3), -1.0, 1.0, np.ones((1, 3)), np.ones(1), equalities=equalities
        )
