"""The trade-off floor: the best pose inside the joint limits, for each position/orientation weight.

Where the desired pose needs a joint past its limit (Set 2, θ1 ∈ [0, 0.05] rad, around
t ≈ 5–7.5 s), no controller that keeps the limits can track both position and orientation
exactly. For each sample time t and each weight w ∈ [0, 1] the floor solves

    min_q  w·‖p_d(t) − p(q)‖² + (1 − w)·‖log(R_d(t) R(q)ᵀ)‖²   s.t.  q_min ≤ q ≤ q_max

(a bound-constrained nonlinear least-squares problem) and takes, per weight, the max over t
of the normalised position error ‖p_d − p‖/√3 (Section V-A) and of the geodesic angle
‖log(R_d Rᵀ)‖. That curve is what the joint position limits allow. On Set 2 the worst
sample is the same for every weight, to one sample (t = 6.38–6.39 s,
:attr:`TradeoffFloor.worst_time`), so the curve is that instant's own trade-off: a run
inside the limits has errors on or above it there, and its max errors cannot lie below the
curve (:meth:`TradeoffFloor.factor` says how
far above they are). Joint velocity limits are not part of this static floor: each sample
is solved on its own, as if the arm could be anywhere inside the box at every instant, so a
controller with |θ̇| bounds can only be further from it. The problem is not convex; the
tests check the solutions against scipy's solver and against another seed.

The solver is a projected Levenberg–Marquardt method, after Kanzow, Yamashita & Fukushima
("Levenberg–Marquardt methods with strong local convergence properties for solving
nonlinear equations with convex constraints", J. Comput. Appl. Math. 172, 2004): the step
solves ``(J_rᵀJ_r + μ·(diag(J_rᵀJ_r) + ε)) Δ = −J_rᵀ r`` (Marquardt's scaling, ε =
:data:`DIAGONAL_FLOOR`) on the joints not held at a bound (a joint at a bound whose gradient
points outwards), is projected onto the box, and is kept only if it lowers the cost; μ starts
at 1e-3, falls threefold after a kept step (to no less than 1e-15) and rises fourfold after
a refused one. The orientation residual's Jacobian is taken as ``−J_ω``: that is exact for
the gradient of ``½‖log(R_d Rᵀ)‖²`` (the Riemannian gradient of half a squared geodesic
distance is minus the log itself) and an approximation only in the Gauss–Newton curvature,
so the fixed points are the true stationary points.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pyclik._jit import jit
from pyclik.control.compiled import forward_kinematics, geometric_jacobian, so3_log_of_product
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.paper.runs import HARD_POSE, HARD_POSITION_FIRST, HARD_WEIGHTED
from pyclik.robot.chain import SerialChain
from pyclik.sim.simulation import SimulationResult
from pyclik.typing import FloatArray

IndexArray = npt.NDArray[np.intp]

TRADEOFF_SEED = "set2_kp2_with"
"""The reproduction's run whose configurations seed its trade-off floor (Set 2, K_p2, avoidance)."""

TRADEOFF_RUNS = {
    "set2_kp1_without": "soft: K_p1, no avoidance",
    "set2_kp1_with": "soft: K_p1, avoidance",
    "set2_kp2_without": "soft: K_p2, no avoidance",
    "set2_kp2_with": "soft: K_p2, avoidance",
    HARD_POSITION_FIRST: "hard: SNS, position first",
    HARD_WEIGHTED: "hard: QP, position weighted 1e4",
    HARD_POSE: "hard: SNS, one 6-D level",
}
"""The reproduction's runs placed against its floor, by key, with their labels there; the
tuned soft run follows them when the tuning ran. A new method is one more entry. The hard
runs are :func:`pyclik.paper.runs.hard_runs`'s; the QP's appears only where daqp is installed."""

TUNED_LABEL = "soft: tuned (pyclik tune)"
"""Label of the tuned soft run, placed after :data:`TRADEOFF_RUNS` when the tuning ran."""


WEIGHT_RATIOS = np.logspace(-2.0, 7.0, 19)
"""Default ``w/(1 − w)``, half a decade apart: from orientation almost alone (1e-2: the angle
error is then ~1e-6 rad, the position error within 1e-5 of its limit for exact orientation)
to position almost alone (1e7: ~5e-8 m, the angle error within 1e-4 of its limit). w = 0
or 1 exactly would leave the other error undetermined (a 7-joint arm has many poses with the
same position), so the ends of the curve are these limits, not the two single-task optima."""

STEP_TOLERANCE = 1e-12
"""A sample has converged when a step, accepted or not, moves no joint by more than this
[rad]: near the solution steps shrink at least linearly, so the errors are then converged to
far below the 3 digits the report prints."""

ZERO_ERROR = 1e-9
"""Errors below this [m, rad] count as zero: where the limits do not bind, a sample converges
to an exact pose, ~1e-16 m and rad."""

DIAGONAL_FLOOR = 1e-12
"""ε added to Marquardt's diagonal, so that a joint with no effect on the task is still damped."""

MAX_ITERATIONS = 200
"""Levenberg–Marquardt iterations per weight before a sample counts as not converged."""


@jit
def _pose_errors(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    q: FloatArray,
    positions: FloatArray,
    rotations: FloatArray,
    errors: FloatArray,
    jacobians: FloatArray,
) -> None:
    """``[p_d − p; log(R_d Rᵀ)]`` into ``errors`` (K, 6) and J into ``jacobians`` (K, 6, n)."""
    n = axes.shape[0]
    frames = np.empty((n + 1, 3, 4))
    for k in range(q.shape[0]):
        forward_kinematics(placements, axes, tool, q[k], frames)
        geometric_jacobian(frames, axes, jacobians[k])
        for a in range(3):
            errors[k, a] = positions[k, a] - frames[n, a, 3]
        so3_log_of_product(rotations[k], frames[n, :, :3], errors[k, 3:])


@dataclass(frozen=True, eq=False)
class TradeoffFloor:
    """The best poses inside the joint limits per sample and weight, and the floor curve.

    Attributes:
        weights: Position weights w, (W,), increasing; orientation weighs 1 − w.
        time: Sample times t [s], (K,).
        joint_positions: The solutions q [rad], (W, K, n), inside the limits.
        position_errors: Normalised position error ‖p_d − p‖/√3 of each solution [m], (W, K).
        angle_errors: Geodesic angle ‖log(R_d Rᵀ)‖ of each solution [rad], (W, K).
        iterations: Largest iteration count of any sample at each weight, (W,).
        wall_time: Time to compute the floor [s].
    """

    weights: FloatArray
    time: FloatArray
    joint_positions: FloatArray
    position_errors: FloatArray
    angle_errors: FloatArray
    iterations: FloatArray
    wall_time: float

    @property
    def position_error_max(self) -> FloatArray:
        """Max over t of the normalised position error at each weight [m], (W,)."""
        result: FloatArray = self.position_errors.max(axis=1)
        return result

    @property
    def angle_error_max(self) -> FloatArray:
        """Max over t of the geodesic angle error at each weight [rad], (W,)."""
        result: FloatArray = self.angle_errors.max(axis=1)
        return result

    @property
    def bound_samples(self) -> npt.NDArray[np.bool_]:
        """Samples where the limits cost some error at some weight (over ZERO_ERROR), (K,)."""
        missed = (self.position_errors > ZERO_ERROR) | (self.angle_errors > ZERO_ERROR)
        result: npt.NDArray[np.bool_] = np.any(missed, axis=0)
        return result

    @property
    def binds(self) -> bool:
        """Whether the limits cost any error: some sample misses its pose by over ZERO_ERROR.

        With l3 = 0.286 m, for instance, every pose of the path is reachable with θ1 inside
        [0, 0.05] rad, and the floor is zero at every weight.
        """
        return bool(
            self.position_error_max[0] > ZERO_ERROR or self.angle_error_max[-1] > ZERO_ERROR
        )

    @property
    def worst_time(self) -> FloatArray:
        """Sample time of the largest angle error at each weight [s], (W,).

        Where it is one sample for every weight (on Set 2 to one sample, t = 6.38–6.39 s)
        and the position error peaks there too, the curve is that sample's own trade-off,
        which every run inside the limits must respect at that instant: the curve is then a
        floor of the max errors, not only of the weighted costs.
        """
        result: FloatArray = self.time[np.argmax(self.angle_errors, axis=1)]
        return result

    def factor(self, position_error: float, angle_error: float) -> float:
        """How many times the floor a run's (max position, max angle) errors are.

        The point is scaled towards the origin, both errors by the same factor, until it
        meets the floor curve: on log axes that is a shift along the diagonal, and
        ``log10`` of the factor is the distance along it in decades. 1 is on the floor;
        2 means both errors are twice what the limits allow at that ratio of the two;
        below 1 is a run better than the floor, which only a run that leaves the limits
        can be. The curve is the polyline through the weights' points in log space,
        extended flat from its two ends (the floor for exact position bounds the angle
        error from below whatever the position error, and likewise for exact orientation).

        Args:
            position_error: The run's max normalised position error [m], > 0.
            angle_error: The run's max geodesic angle error [rad], > 0.

        Returns:
            The factor; ``inf`` where the floor is zero (not :attr:`binds`).

        Raises:
            InvalidInputError: An error is not finite and positive.
        """
        if (
            not (math.isfinite(position_error) and math.isfinite(angle_error))
            or min(position_error, angle_error) <= 0.0
        ):
            raise InvalidInputError(
                f"TradeoffFloor.factor: expected finite positive errors, got position "
                f"{position_error} m, angle {angle_error} rad"
            )
        if not self.binds:
            return math.inf
        log_p, log_a = self._log_curve()
        slope = math.log10(angle_error) - math.log10(position_error)
        # log a − log p falls along the curve, from position-weighted to orientation-weighted.
        gap = log_a - log_p
        if slope >= gap[0]:
            return float(angle_error / 10.0 ** log_a[0])
        if slope <= gap[-1]:
            return float(position_error / 10.0 ** log_p[-1])
        i = int(np.nonzero(gap > slope)[0][-1])
        u = (slope - gap[i]) / (gap[i + 1] - gap[i])
        return float(position_error / 10.0 ** (log_p[i] + u * (log_p[i + 1] - log_p[i])))

    def _log_curve(self) -> tuple[FloatArray, FloatArray]:
        """``log10`` of the curve's points with both errors positive, position weight falling."""
        p, a = self.position_error_max[::-1], self.angle_error_max[::-1]
        keep = (p > 0.0) & (a > 0.0)
        return np.log10(p[keep]), np.log10(a[keep])


@dataclass(frozen=True)
class MethodDistance:
    """Where one run lies against the floor.

    Attributes:
        label: The method's name.
        position_error_max: Its max normalised position error [m].
        angle_error_max: Its max geodesic angle error [rad].
        factor: :meth:`TradeoffFloor.factor` of those two errors.
        limit_violation_samples: Its samples past a position limit: a run with some can
            be below the floor (factor < 1).
    """

    label: str
    position_error_max: float
    angle_error_max: float
    factor: float
    limit_violation_samples: int

    @property
    def inside_limits(self) -> bool:
        """Whether the run kept every joint inside its position limits."""
        return self.limit_violation_samples == 0


def method_distances(
    floor: TradeoffFloor, methods: Sequence[tuple[str, SimulationResult]]
) -> list[MethodDistance]:
    """Each ``(label, run)`` of ``methods`` placed against ``floor``, in order."""
    placed = []
    for label, run in methods:
        metrics = run.metrics()
        placed.append(
            MethodDistance(
                label,
                metrics.position_error_max,
                metrics.angle_error_max,
                floor.factor(metrics.position_error_max, metrics.angle_error_max),
                metrics.limit_violation_samples,
            )
        )
    return placed


def weights_from_ratios(ratios: FloatArray) -> FloatArray:
    """Position weights ``w = ρ/(1 + ρ)`` from ratios ``ρ = w/(1 − w)``, (W,)."""
    result: FloatArray = ratios / (1.0 + ratios)
    return result


def tradeoff_floor(
    chain: SerialChain, run: SimulationResult, weights: FloatArray | None = None
) -> TradeoffFloor:
    """Best poses inside ``chain``'s limits for ``run``'s desired poses, at every sample.

    Each sample starts from ``run``'s configuration there, clipped into the limits, at the
    middle weight; each other weight starts from its neighbour's solution at the same sample,
    outwards to both ends (continuation in w: the solutions move little from one weight to
    the next, and the ill-conditioned ends, where one error weighs up to 1e7 times the other,
    start close to their solution). All samples of one weight are solved together, and the
    whole run is solved: a sample where the limits do not bind converges in a few
    iterations to zero error.

    Args:
        chain: The arm with its joint limits.
        run: A run along the task; its desired poses are the targets and its joint
            positions the seeds.
        weights: Position weights w in [0, 1], increasing; default
            :data:`WEIGHT_RATIOS` as weights.

    Raises:
        InvalidInputError: Weights outside [0, 1] or not increasing, or a run of another arm.
        NumericalError: A sample did not converge in :data:`MAX_ITERATIONS`.
    """
    started = time.perf_counter()
    w = weights_from_ratios(WEIGHT_RATIOS) if weights is None else np.asarray(weights, float)
    if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0.0) or w[0] < 0.0 or w[-1] > 1.0:
        raise InvalidInputError(
            f"tradeoff_floor: weights must be at least two increasing values in [0, 1], got {w}"
        )
    if run.joint_positions.shape[1] != chain.dof:
        raise InvalidInputError(
            f"tradeoff_floor: run {run.label!r} has {run.joint_positions.shape[1]} joints, "
            f"{chain.name} has {chain.dof}"
        )
    seed = np.clip(run.joint_positions, chain.lower, chain.upper)
    solutions = np.empty((w.size, *seed.shape))
    errors = np.empty((w.size, seed.shape[0], 6))
    iterations = np.empty(w.size)
    middle = w.size // 2
    # From the middle weight outwards, each weight from its neighbour's solutions.
    for index in [*range(middle, w.size), *range(middle - 1, -1, -1)]:
        neighbour = index - 1 if index > middle else index + 1
        start = seed if index == middle else solutions[neighbour]
        solutions[index], errors[index], iterations[index] = _solve(
            chain, run, start, float(w[index])
        )
    return TradeoffFloor(
        weights=w,
        time=run.time.copy(),
        joint_positions=solutions,
        position_errors=np.linalg.norm(errors[..., :3], axis=2) / math.sqrt(3.0),
        angle_errors=np.linalg.norm(errors[..., 3:], axis=2),
        iterations=iterations,
        wall_time=time.perf_counter() - started,
    )


def _solve(
    chain: SerialChain, run: SimulationResult, start: FloatArray, weight: float
) -> tuple[FloatArray, FloatArray, int]:
    """Projected Levenberg–Marquardt for all samples at one weight (module docstring).

    Returns:
        ``(q, errors, iterations)``: solutions (K, n), their ``[p_d − p; log(R_d Rᵀ)]``
        (K, 6) and the most iterations any sample took.
    """
    lower, upper = chain.lower, chain.upper
    scale = np.sqrt(np.repeat([weight, 1.0 - weight], 3))
    # Writable copies of the chain's read-only arrays: the kernels _pose_errors calls are
    # then the ones compiled for the batch's writable arrays, not compiled a second time.
    placements, axes, tool = chain.placements.copy(), chain.kernel_axes.copy(), chain.tool.copy()

    def evaluate(at: FloatArray, rows: IndexArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        errors = np.empty((rows.size, 6))
        jacobians = np.empty((rows.size, 6, chain.dof))
        _pose_errors(
            placements,
            axes,
            tool,
            at,
            run.desired_positions[rows],
            run.desired_rotations[rows],
            errors,
            jacobians,
        )
        return errors, jacobians, np.sum((scale * errors) ** 2, axis=1)

    q = start.copy()
    every = np.arange(q.shape[0])
    errors, jacobians, cost = evaluate(q, every)
    damping = np.full(q.shape[0], 1e-3)
    active = np.ones(q.shape[0], dtype=bool)
    eye = np.eye(chain.dof)
    for iteration in range(1, MAX_ITERATIONS + 1):
        rows = every[active]
        jr = -scale[:, None] * jacobians[rows]  # ∂r/∂q for r = scale ⊙ errors
        gradient = np.einsum("kij,ki->kj", jr, scale * errors[rows])
        qa = q[rows]
        free = ~(((qa <= lower) & (gradient > 0.0)) | ((qa >= upper) & (gradient < 0.0)))
        normal = np.einsum("kij,kil->kjl", jr, jr)
        diagonal = np.einsum("kjj->kj", normal) + DIAGONAL_FLOOR
        system = normal + damping[rows, None, None] * (diagonal[:, :, None] * eye)
        system = np.where(free[:, :, None] & free[:, None, :], system, eye)
        step = np.linalg.solve(system, np.where(free, -gradient, 0.0)[..., None])[..., 0]
        trial = np.clip(qa + step, lower, upper)
        trial_errors, trial_jacobians, trial_cost = evaluate(trial, rows)
        better = trial_cost < cost[rows]
        kept = rows[better]
        q[kept] = trial[better]
        errors[kept] = trial_errors[better]
        jacobians[kept] = trial_jacobians[better]
        cost[kept] = trial_cost[better]
        damping[kept] = np.maximum(damping[kept] / 3.0, 1e-15)
        damping[rows[~better]] *= 4.0
        active[rows[np.max(np.abs(trial - qa), axis=1) <= STEP_TOLERANCE]] = False
        if not np.any(active):
            return q, errors, iteration
    raise NumericalError(
        f"tradeoff_floor: {np.count_nonzero(active)} samples did not converge in "
        f"{MAX_ITERATIONS} iterations at w = {weight:.6g}"
    )
