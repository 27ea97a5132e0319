"""Positional inverse kinematics to convergence: the hard-limit step used as a solver.

Each iteration is one call of the compiled SNS step
(:func:`pyclik.control.compiled.sns_clik_step`) with gains ``K_p = 1`` [1/s], no desired
twist and period ``dt = 1`` s, so that ``θ̇ dt`` solves ``J Δq = X_d − X`` (eq. 6 with
``V_d = 0``): a full Gauss–Newton step on the pose error, whose orientation part is the
log map ``log(R_d Rᵀ)``. The box of :func:`pyclik.control.bounds.velocity_box_kernel` with
no velocity or acceleration limit is then ``(q_min − q)/dt <= θ̇ <= (q_max − q)/dt``: SNS
saturates the joints that would leave their position limits and moves the others instead,
so every iterate stays inside the limits (each iterate is clipped into them as well, which
only removes the rounding of ``q + θ̇ dt``). SNS's adaptive damping (Chiaverini et al.
1994) steadies the steps near singular configurations. K_p is lowered where the pose error
is large (a Newton step is trusted for 0.2 m and 1 rad), and where the Newton step would
leave the limits it is lowered until the step fits, down to a tenth; there, and wherever no
level is damped, SNS's answer is ``J⁺ v`` and the kernel computes it directly
(:func:`_unconstrained_step`), calling the SNS step itself everywhere else.

An attempt stops when both errors are below their tolerances (success), or after
``max_iterations`` steps; then the solver restarts from a configuration drawn uniformly
inside the limits (``[−π, π]`` for an unlimited joint), up to ``restarts`` times. The
draws come from SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014) seeded per target, so a batch gives the same answers as one
solve at a time, whatever the number of threads.

A target farther from the first joint than :attr:`SerialChain.reach
<pyclik.robot.chain.SerialChain.reach>` is unreachable in every configuration: the solver
reports failure at once, with the seed and its errors.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from pyclik._jit import inline_jit, jit, parallel_jit
from pyclik._validation import as_positive
from pyclik.control.compiled import (
    DIAGNOSTICS_SIZE,
    MAX_LEVELS,
    Hard,
    Setting,
    _cholesky,
    _gram,
    _inverse_from_cholesky,
    _kinematics_and_task,
    _product,
    _transposed_product,
    pack_hard_settings,
    pack_settings,
    sns_clik_step,
)
from pyclik.control.compiled_sns import _CUBIC_CONDITION, _all_finite, _smallest_eigenvalue
from pyclik.control.controller import ClikController, TaskName
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.robot.chain import SerialChain
from pyclik.typing import FloatArray

DEFAULT_POSITION_TOLERANCE = 1e-6
"""Largest accepted ``‖p_d − p‖`` of a solution [m]."""

DEFAULT_ANGLE_TOLERANCE = 1e-5
"""Largest accepted ``‖log(R_d Rᵀ)‖`` of a solution [rad]."""

DEFAULT_MAX_ITERATIONS = 50
"""Steps of one attempt before the solver restarts from a random configuration."""

DEFAULT_RESTARTS = 300
"""Random restarts after the seeded attempt, before the solver reports failure."""

DEFAULT_DAMPING_SQ = 1e-6
"""λ²_max of SNS's adaptive damping in IK, far below the controller's
:data:`~pyclik.control.sns.DEFAULT_MAX_DAMPING_SQ` (1e-3): a damped step corrects only
``σ²/(σ² + λ²)`` of the error along a direction of singular value σ, so near a singular
solution the controller's damping slows the last steps until the attempt stalls (on
Talos's arm 3.5 % of the benchmark's targets failed so)."""

DEFAULT_DAMPING_THRESHOLD = 1e-3
"""ε of that damping in IK: σ_min below it is damped (the controller's default is 1e-2)."""

TARGET_ROTATION_TOLERANCE = 1e-9
"""Largest accepted ``max|RᵀR − I|`` of a target's rotation: it is projected onto SO(3),
which must not move it by more than a tiny fraction of the angle tolerance."""

_UNLIMITED_SPAN = math.pi
"""Restarts draw an unlimited revolute joint from ``[−π, π]`` [rad]: one full turn."""

_MAX_POSITION_STEP = 0.2
"""Largest position error [m] one step corrects in full; a larger one is scaled to it."""

_MAX_ANGLE_STEP = 1.0
"""Largest rotation error [rad] one step corrects in full."""

_ANGLE_LENGTH = 0.1
"""Metres per radian in the progress measure ``‖p_d − p‖ + this·‖log(R_d Rᵀ)‖`` [m]."""

_PROGRESS = 0.9
"""A step makes progress when the measure falls below this fraction of its best so far."""

_SHORTEST_STEP = 0.1
"""Where the Newton step leaves the limits, the solver shortens it (a smaller K_p) down to
this fraction of the full step, and beyond that takes the SNS step, which saturates joints
instead: a shortened step costs a Cholesky solve, an SNS step that scales its task up to
n² of them (on the humanoid, 1.5× faster solves than taking SNS at the first overshoot)."""

_STALL_ITERATIONS = 3
"""Steps in a row without progress before the attempt is abandoned for a restart."""

_REACH_MARGIN = 1e-9
"""Relative slack on :attr:`SerialChain.reach` before a target counts as out of reach."""

_UNIT = 1.0 / 9007199254740992.0
"""``2⁻⁵³``: a 53-bit integer times this is a uniform double in [0, 1)."""


@dataclass(frozen=True, eq=False)
class IkResult:
    """The answer of :func:`solve_ik` for one target.

    Attributes:
        q: Joint positions [rad], (n,), always inside the chain's limits; the solution when
            ``success``, else the last iterate of the last attempt (the seed when the target
            is out of reach).
        success: Whether both errors of ``q`` are within their tolerances.
        position_error: ``‖p_d − p(q)‖`` [m].
        angle_error: ``‖log(R_d R(q)ᵀ)‖`` [rad].
        iterations: Steps taken over all attempts.
        restarts: Random restarts taken (0 where the seeded attempt converged).
    """

    q: FloatArray
    success: bool
    position_error: float
    angle_error: float
    iterations: int
    restarts: int


@dataclass(frozen=True, eq=False)
class IkBatchResult:
    """The answers of :func:`solve_ik_batch`, one row per target.

    Attributes:
        q: Joint positions [rad], (m, n), inside the limits.
        success: (m,) booleans.
        position_error: (m,) [m].
        angle_error: (m,) [rad].
        iterations: (m,) steps over all attempts.
        restarts: (m,) random restarts taken.
    """

    q: FloatArray
    success: npt.NDArray[np.bool_]
    position_error: FloatArray
    angle_error: FloatArray
    iterations: npt.NDArray[np.int64]
    restarts: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.success.shape[0])

    def __getitem__(self, index: int) -> IkResult:
        """The answer for target ``index`` as :class:`IkResult`."""
        return IkResult(
            q=self.q[index].copy(),
            success=bool(self.success[index]),
            position_error=float(self.position_error[index]),
            angle_error=float(self.angle_error[index]),
            iterations=int(self.iterations[index]),
            restarts=int(self.restarts[index]),
        )


class IkSolver:
    """Positional IK for one chain with fixed settings; build once, solve many times.

    Args:
        chain: The arm; its position limits bound every iterate.
        position_tolerance: Largest accepted position error [m].
        angle_tolerance: Largest accepted rotation error [rad].
        max_iterations: Steps per attempt.
        restarts: Random restarts after the first attempt.
        damping_sq: λ²_max of SNS's adaptive damping.
        damping_threshold: ε of that damping: σ_min below it is damped.

    Raises:
        InvalidInputError: A chain that is not a :class:`SerialChain`, a non-positive
            tolerance, a count below its least value, or a bad damping setting.
    """

    def __init__(
        self,
        chain: SerialChain,
        *,
        position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
        angle_tolerance: float = DEFAULT_ANGLE_TOLERANCE,
        max_iterations: int = DEFAULT_MAX_ITERATIONS,
        restarts: int = DEFAULT_RESTARTS,
        damping_sq: float = DEFAULT_DAMPING_SQ,
        damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
    ) -> None:
        if not isinstance(chain, SerialChain):
            raise InvalidInputError(f"chain: expected a SerialChain, got {type(chain).__name__}")
        controller = ClikController(
            chain,
            solver=SolverKind.SNS,
            gains=1.0,
            damping_sq=damping_sq,
            priorities=(TaskName.POSITION, TaskName.ORIENTATION),
            damping_threshold=damping_threshold,
            # A static target: no motion over a period whose curvature could be predicted.
            curvature_compensation=False,
        )
        self.chain = chain
        self.tolerances = np.array(
            [
                as_positive("position_tolerance [m]", position_tolerance),
                as_positive("angle_tolerance [rad]", angle_tolerance),
            ]
        )
        self.max_iterations = _as_count("max_iterations", max_iterations, 1)
        self.restarts = _as_count("restarts", restarts, 0)
        self._placements = np.ascontiguousarray(chain.placements)
        self._axes = chain.kernel_axes
        self._tool = np.ascontiguousarray(chain.tool)
        self._settings = pack_settings(controller)
        self._hard = pack_hard_settings(controller)
        self._lower = np.ascontiguousarray(chain.lower)
        self._upper = np.ascontiguousarray(chain.upper)
        self._draw_low, self._draw_high = _draw_range(chain)
        self._first_joint = chain.first_joint_position
        self._reach = chain.reach * (1.0 + _REACH_MARGIN)
        self._no_seed = np.full((1, chain.dof), np.nan)

    def solve(self, target_pose: object, seed: object = None, *, random_seed: int = 0) -> IkResult:
        """Joint positions that put the tool at ``target_pose``, inside the limits.

        Args:
            target_pose: Desired tool pose in the base frame, a (4, 4) homogeneous
                transform [m] whose rotation is orthonormal to
                :data:`TARGET_ROTATION_TOLERANCE`.
            seed: Start of the first attempt [rad], (n,), clipped into the limits; default
                a random configuration inside them.
            random_seed: Seed of the restarts' draws (and of the first start without
                ``seed``), an integer >= 0.

        Returns:
            The solution or, with ``success`` False, the last iterate; no exception for an
            unreachable target.

        Raises:
            InvalidInputError: A target of the wrong shape, non-finite, or whose last row is
                not ``[0, 0, 0, 1]``; a seed of the wrong length or non-finite.
            NotARotationError: The target's rotation is not a rotation matrix.
        """
        pose = _as_float("target_pose", target_pose)
        start = self._no_seed[0] if seed is None else _as_float("seed [rad]", seed)
        # A quick test of the common case; anything else goes through the full checks of
        # _solve, which name what is wrong (or solve, where the quick test was too strict).
        if (
            pose.shape != (4, 4)
            or start.shape != (self.chain.dof,)
            or (seed is not None and not math.isfinite(float(start @ start)))
            or _bad_target(pose[None], TARGET_ROTATION_TOLERANCE)[1] != _TARGET_OK
        ):
            return self._solve(
                pose[None], None if seed is None else start[None], random_seed, single=True
            )[0]
        q = np.empty(self.chain.dof)
        errors = np.empty(2)
        counts = np.empty(2, dtype=np.int64)
        success = _ik_kernel(
            self._placements,
            self._axes,
            self._tool,
            self._settings,
            self._hard,
            self._lower,
            self._upper,
            self._draw_low,
            self._draw_high,
            self._first_joint,
            self._reach,
            self.tolerances,
            self.max_iterations,
            self.restarts,
            pose,
            start,
            np.uint64(_as_seed_number(random_seed)),
            q,
            errors,
            counts,
        )
        return IkResult(
            q=q,
            success=bool(success),
            position_error=float(errors[0]),
            angle_error=float(errors[1]),
            iterations=int(counts[0]),
            restarts=int(counts[1]),
        )

    def solve_batch(
        self,
        targets: object,
        seeds: object = None,
        *,
        random_seed: int = 0,
    ) -> IkBatchResult:
        """:meth:`solve` for many targets at once, compiled and spread over the CPU cores.

        Target ``i`` gets the random seed ``random_seed + i``, so row ``i`` equals
        ``solve(targets[i], seeds[i], random_seed=random_seed + i)``.

        Args:
            targets: Desired tool poses, (m, 4, 4).
            seeds: Starts [rad], (m, n), or None for random ones.
            random_seed: Seed of target 0's draws; target i uses ``random_seed + i``.

        Raises:
            InvalidInputError: As :meth:`solve`, naming the target or seed row.
            NotARotationError: As :meth:`solve`.
        """
        return self._solve(
            _as_float("targets", targets),
            None if seeds is None else _as_float("seeds [rad]", seeds),
            random_seed,
            single=False,
        )

    def _solve(
        self, poses: FloatArray, seeds: FloatArray | None, random_seed: int, *, single: bool
    ) -> IkBatchResult:
        """Check the targets and seeds, named as the calling method names them; solve."""
        names = ("target_pose", "seed") if single else ("targets", "seeds")
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            shape = poses.shape[1:] if single else poses.shape
            wanted = "(4, 4)" if single else "(m, 4, 4)"
            raise InvalidInputError(
                f"{names[0]}: expected shape {wanted} for {self.chain.name}, got shape {shape}"
            )
        count = poses.shape[0]
        self._check_targets(poses, names[0], single)
        starts = self._no_seed if seeds is None else seeds
        if seeds is None and count != 1:
            starts = np.full((count, self.chain.dof), np.nan)
        elif seeds is not None:
            self._check_seeds(starts, count, names[1], single)
        q = np.empty((count, self.chain.dof))
        errors = np.empty((count, 2))
        counts = np.empty((count, 2), dtype=np.int64)
        success = np.empty(count, dtype=np.bool_)
        kernel = _ik_rows_kernel if count == 1 else _ik_batch_kernel
        kernel(
            self._placements,
            self._axes,
            self._tool,
            self._settings,
            self._hard,
            self._lower,
            self._upper,
            self._draw_low,
            self._draw_high,
            self._first_joint,
            self._reach,
            self.tolerances,
            self.max_iterations,
            self.restarts,
            poses,
            starts,
            np.uint64(_as_seed_number(random_seed)),
            q,
            errors,
            counts,
            success,
        )
        return IkBatchResult(
            q=q,
            success=success,
            position_error=errors[:, 0],
            angle_error=errors[:, 1],
            iterations=counts[:, 0],
            restarts=counts[:, 1],
        )

    def _check_targets(self, poses: FloatArray, name: str, single: bool) -> None:
        """Raise on the first target that is not a rigid transform (:func:`_bad_target`)."""
        index, problem = _bad_target(poses, TARGET_ROTATION_TOLERANCE)
        if problem == _TARGET_OK:
            return
        label = name if single else f"{name}[{index}]"
        target = poses[index]
        if problem == _TARGET_NOT_FINITE:
            raise InvalidInputError(f"{label}: expected finite values, got {target.tolist()}")
        if problem == _TARGET_LAST_ROW:
            raise InvalidInputError(
                f"{label}: expected a homogeneous transform for {self.chain.name} with last "
                f"row [0, 0, 0, 1], got {target[3].tolist()}"
            )
        rotation = target[:3, :3]
        raise NotARotationError(
            f"{label}: expected a rotation matrix (max|RᵀR − I| <= "
            f"{TARGET_ROTATION_TOLERANCE:g}, det = +1), got max|RᵀR − I| = "
            f"{np.max(np.abs(rotation.T @ rotation - np.eye(3))):.3g}, "
            f"det = {np.linalg.det(rotation):.3g}"
        )

    def _check_seeds(self, seeds: FloatArray, count: int, name: str, single: bool) -> None:
        n = self.chain.dof
        if seeds.shape != (count, n):
            shape = seeds.shape[1:] if single else seeds.shape
            wanted = f"({n},)" if single else f"({count}, {n})"
            raise InvalidInputError(
                f"{name} [rad]: expected shape {wanted} for {self.chain.name}, got shape {shape}"
            )
        if not np.all(np.isfinite(seeds)):
            row = int(np.argwhere(~np.isfinite(seeds))[0, 0])
            label = name if single else f"{name}[{row}]"
            raise InvalidInputError(
                f"{label} [rad]: expected finite joint positions, got {seeds[row].tolist()}"
            )


def _draw_range(chain: SerialChain) -> tuple[FloatArray, FloatArray]:
    """Where restarts draw each joint [rad, m]: its limits, one turn where one side is open.

    A revolute joint unlimited on both sides is drawn in [−π, π]; one limited on one side
    only in the turn from that limit inwards, so that every draw is inside the limits.

    Raises:
        InvalidInputError: A prismatic joint without both limits: it has no range to draw in.
    """
    lower, upper = chain.lower, chain.upper
    open_prismatic = chain.prismatic & ~(np.isfinite(lower) & np.isfinite(upper))
    if np.any(open_prismatic):
        j = int(np.argmax(open_prismatic))
        raise InvalidInputError(
            f"{chain.name}: IK restarts need finite limits [m] on prismatic joint "
            f"{chain.joint_names[j]}, got [{lower[j]}, {upper[j]}]"
        )
    turn = 2.0 * _UNLIMITED_SPAN
    low = np.where(
        np.isfinite(lower), lower, np.where(np.isfinite(upper), upper - turn, -_UNLIMITED_SPAN)
    )
    high = np.where(
        np.isfinite(upper), upper, np.where(np.isfinite(lower), lower + turn, _UNLIMITED_SPAN)
    )
    return low, high


def _as_float(name: str, value: object) -> FloatArray:
    """``value`` as a C-contiguous float64 array, without a copy where it already is one."""
    try:
        return np.ascontiguousarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected numbers, got {type(value).__name__} {value!r}"
        ) from exc


def _as_count(name: str, value: object, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise InvalidInputError(f"{name}: expected an integer >= {least}, got {value!r}")
    return int(value)


def _as_seed_number(seed: object) -> int:
    """The random seed, an integer >= 0, modulo 2⁶⁴."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError(f"random_seed: expected an integer >= 0, got {seed!r}")
    return int(seed) % (1 << 64)


@functools.lru_cache(maxsize=16)
def _cached_solver(
    chain: SerialChain,
    position_tolerance: float,
    angle_tolerance: float,
    max_iterations: int,
    restarts: int,
    damping_sq: float,
    damping_threshold: float,
) -> IkSolver:
    return IkSolver(
        chain,
        position_tolerance=position_tolerance,
        angle_tolerance=angle_tolerance,
        max_iterations=max_iterations,
        restarts=restarts,
        damping_sq=damping_sq,
        damping_threshold=damping_threshold,
    )


def _solver(chain: SerialChain, *settings: Any) -> IkSolver:
    """The kept solver for these settings, or a new one where they cannot be kept."""
    try:
        return _cached_solver(chain, *settings)
    except TypeError:  # unhashable settings: IkSolver names what is wrong with them
        return _cached_solver.__wrapped__(chain, *settings)


def solve_ik(
    chain: SerialChain,
    target_pose: object,
    seed: object = None,
    *,
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
    angle_tolerance: float = DEFAULT_ANGLE_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    restarts: int = DEFAULT_RESTARTS,
    random_seed: int = 0,
    damping_sq: float = DEFAULT_DAMPING_SQ,
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
) -> IkResult:
    """:meth:`IkSolver.solve` through a solver kept for the last 16 chains and settings.

    Raises:
        InvalidInputError: As :class:`IkSolver` and :meth:`IkSolver.solve`.
        NotARotationError: As :meth:`IkSolver.solve`.
    """
    solver = _solver(
        chain,
        position_tolerance,
        angle_tolerance,
        max_iterations,
        restarts,
        damping_sq,
        damping_threshold,
    )
    return solver.solve(target_pose, seed, random_seed=random_seed)


def solve_ik_batch(
    chain: SerialChain,
    targets: object,
    seeds: object = None,
    *,
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
    angle_tolerance: float = DEFAULT_ANGLE_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    restarts: int = DEFAULT_RESTARTS,
    random_seed: int = 0,
    damping_sq: float = DEFAULT_DAMPING_SQ,
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
) -> IkBatchResult:
    """:meth:`IkSolver.solve_batch` through a solver kept as :func:`solve_ik` keeps it.

    Raises:
        InvalidInputError: As :class:`IkSolver` and :meth:`IkSolver.solve_batch`.
        NotARotationError: As :meth:`IkSolver.solve_batch`.
    """
    solver = _solver(
        chain,
        position_tolerance,
        angle_tolerance,
        max_iterations,
        restarts,
        damping_sq,
        damping_threshold,
    )
    return solver.solve_batch(targets, seeds, random_seed=random_seed)


_TARGET_OK = 0
_TARGET_NOT_FINITE = 1
_TARGET_LAST_ROW = 2
_TARGET_NOT_A_ROTATION = 3


@jit
def _bad_target(poses: FloatArray, tolerance: float) -> tuple[int, int]:
    """The first pose that is not finite, not ``[R p; 0 0 0 1]`` or whose R is no rotation.

    Returns:
        Its index and which of the three (``_TARGET_*``), or ``(-1, _TARGET_OK)``.
    """
    for index in range(poses.shape[0]):
        pose = poses[index]
        for a in range(4):
            for b in range(4):
                if not math.isfinite(pose[a, b]):
                    return index, _TARGET_NOT_FINITE
        if pose[3, 0] != 0.0 or pose[3, 1] != 0.0 or pose[3, 2] != 0.0 or pose[3, 3] != 1.0:
            return index, _TARGET_LAST_ROW
        for a in range(3):
            for b in range(3):
                dot = pose[0, a] * pose[0, b] + pose[1, a] * pose[1, b] + pose[2, a] * pose[2, b]
                if abs(dot - (1.0 if a == b else 0.0)) > tolerance:
                    return index, _TARGET_NOT_A_ROTATION
        determinant = (
            pose[0, 0] * (pose[1, 1] * pose[2, 2] - pose[1, 2] * pose[2, 1])
            - pose[0, 1] * (pose[1, 0] * pose[2, 2] - pose[1, 2] * pose[2, 0])
            + pose[0, 2] * (pose[1, 0] * pose[2, 1] - pose[1, 1] * pose[2, 0])
        )
        if determinant <= 0.0:
            return index, _TARGET_NOT_A_ROTATION
    return -1, _TARGET_OK


@jit
def _next_uniform(state: npt.NDArray[np.uint64]) -> float:
    """A uniform double in [0, 1) from SplitMix64, advancing ``state[0]``."""
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * _UNIT


@jit
def _ik_kernel(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    settings: FloatArray,
    hard: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    draw_low: FloatArray,
    draw_high: FloatArray,
    first_joint: FloatArray,
    reach: float,
    tolerances: FloatArray,
    max_iterations: int,
    restarts: int,
    target: FloatArray,
    seed: FloatArray,
    random_seed: np.uint64,
    q: FloatArray,
    errors: FloatArray,
    counts: npt.NDArray[np.int64],
) -> bool:
    """Iterate the SNS step from ``seed`` (NaN: a random start) until the pose is reached.

    Args:
        placements: The chain's fixed transforms, (n, 4, 4).
        axes: The chain's joint axes, (n, 3).
        tool: The chain's tool transform, (4, 4).
        settings: From :func:`~pyclik.control.compiled.pack_settings`.
        hard: From :func:`~pyclik.control.compiled.pack_hard_settings`.
        lower: Lower position limits [rad], (n,).
        upper: Upper position limits [rad], (n,).
        draw_low: Lower end of the restarts' draws [rad], (n,), finite.
        draw_high: Upper end of the restarts' draws [rad], (n,), finite.
        first_joint: Origin of the first joint [m], (3,).
        reach: Largest reachable distance from it [m].
        tolerances: Position [m] and angle [rad] tolerances, (2,).
        max_iterations: Steps per attempt.
        restarts: Random restarts after the first attempt.
        target: Desired tool pose, (4, 4), with an exact rotation.
        seed: Start [rad], (n,), clipped into the limits; NaN for a random one.
        random_seed: Seed of the draws.
        q: Output joint positions [rad], (n,).
        errors: Output position [m] and angle [rad] errors of ``q``, (2,).
        counts: Output steps and restarts taken, (2,).

    Returns:
        Whether ``q`` is within both tolerances.
    """
    n = q.shape[0]
    state = np.empty(1, dtype=np.uint64)
    state[0] = random_seed
    # The seed's own draws, so that a NaN seed is a random start.
    for j in range(n):
        q[j] = min(max(seed[j], lower[j]), upper[j])
        if not math.isfinite(seed[j]):
            q[j] = draw_low[j] + (draw_high[j] - draw_low[j]) * _next_uniform(state)
    desired_position = np.ascontiguousarray(target[:3, 3])
    desired_rotation = np.ascontiguousarray(target[:3, :3])
    no_twist = np.zeros(6)
    # Unused: the log-map feedback of pack_settings ignores the Euler angles.
    no_euler = np.zeros(3)
    no_velocity = np.zeros(n)
    infinite = np.full(n, np.inf)
    stepped = np.empty(n)
    joint_velocity = np.empty(n)
    diagnostics = np.empty(DIAGNOSTICS_SIZE)
    scales = np.empty(MAX_LEVELS + 1)
    saturated_by = np.empty(n, dtype=np.int64)
    scaled_settings = settings.copy()
    gram = np.empty((6, 6))
    factor = np.zeros((6, 6))
    gram_inverse = np.empty((6, 6))
    coefficients = np.empty(6)
    distance = 0.0
    for a in range(3):
        distance += (desired_position[a] - first_joint[a]) ** 2
    out_of_reach = math.sqrt(distance) > reach + tolerances[0]
    threshold_sq = hard[Hard.THRESHOLD] ** 2
    steps = 0
    for attempt in range(restarts + 1):
        if attempt > 0:
            for j in range(n):
                q[j] = draw_low[j] + (draw_high[j] - draw_low[j]) * _next_uniform(state)
        best = math.inf
        stalled = 0
        for iteration in range(max_iterations + 1):
            _, jacobian, error, _, task = _kinematics_and_task(
                placements,
                axes,
                tool,
                settings,
                q,
                desired_position,
                desired_rotation,
                no_twist,
                no_euler,
            )
            position_error = math.sqrt(error[0] ** 2 + error[1] ** 2 + error[2] ** 2)
            angle_error = math.sqrt(error[3] ** 2 + error[4] ** 2 + error[5] ** 2)
            errors[0] = position_error
            errors[1] = angle_error
            counts[0] = steps
            counts[1] = attempt
            if position_error <= tolerances[0] and angle_error <= tolerances[1]:
                return True
            if out_of_reach or iteration == max_iterations:
                break
            progress = position_error + _ANGLE_LENGTH * angle_error
            if progress < _PROGRESS * best:
                best = progress
                stalled = 0
            else:
                stalled += 1
                if stalled >= _STALL_ITERATIONS:
                    break
            # The Newton step is trusted within a bounded pose change: K_p is scaled down.
            gain = min(1.0, _MAX_POSITION_STEP / position_error, _MAX_ANGLE_STEP / angle_error)
            steps += 1
            if _unconstrained_step(
                jacobian,
                task,
                gain,
                q,
                lower,
                upper,
                threshold_sq,
                gram,
                factor,
                gram_inverse,
                coefficients,
                stepped,
            ):
                q[:] = stepped
                continue
            scaled_settings[Setting.GAINS : Setting.GAINS + 6] = gain
            stepped[:] = q
            sns_clik_step(
                placements,
                axes,
                tool,
                scaled_settings,
                hard,
                lower,
                upper,
                infinite,
                q,
                desired_position,
                desired_rotation,
                no_twist,
                no_euler,
                no_velocity,
                stepped,
                1.0,
                True,
                joint_velocity,
                diagnostics,
                scales,
                saturated_by,
            )
            if not _all_finite(stepped):
                break
            for j in range(n):
                q[j] = min(max(stepped[j], lower[j]), upper[j])
        if out_of_reach:
            return False
    # On failure q is the last iterate, whose errors are in ``errors``.
    return False


@inline_jit
def _unconstrained_step(
    jacobian: FloatArray,
    task: FloatArray,
    gain: float,
    q: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold_sq: float,
    gram: FloatArray,
    factor: FloatArray,
    gram_inverse: FloatArray,
    coefficients: FloatArray,
    stepped: FloatArray,
) -> bool:
    """``q + K_p J⁺ e`` into ``stepped`` where that is the SNS step with gain K_p; whether it is.

    ``task`` is ``e`` (gains 1). K_p is the largest gain up to ``gain`` whose step stays
    inside the limits, if that is at least :data:`_SHORTEST_STEP` of ``gain``.

    With both levels met in full and no joint saturated, SNS's two-level solution
    ``J₁⁺v₁ + (J₂P₁)⁺(v₂ − J₂J₁⁺v₁)`` is the minimum-norm solution ``J⁺ v`` of the stacked
    task (eq. 2; Siciliano & Slotine, ICAR 1991). That is SNS's answer when ``q + J⁺ v``
    lies inside the limits and no level is damped: ``σ_min >= ε`` for the position rows
    (the 3 × 3 block ``J₁J₁ᵀ`` of ``J Jᵀ``) and for the orientation rows restricted to the
    position level's null space, whose ``(J₂P₁)(J₂P₁)ᵀ`` is the Schur complement of that
    block, the inverse of the orientation block of ``(J Jᵀ)⁻¹``. Elsewhere (False) the
    caller takes the SNS step itself.
    """
    n = q.shape[0]
    _gram(jacobian, gram)
    if not _cholesky(gram, 0.0, factor):
        return False
    _inverse_from_cholesky(factor, gram_inverse)
    position_smallest, position_condition = _smallest_eigenvalue(
        gram[0, 0], gram[0, 1], gram[0, 2], gram[1, 1], gram[1, 2], gram[2, 2], 3
    )
    # The Schur complement's inverse is the orientation block of (J Jᵀ)⁻¹: its largest
    # eigenvalue is 1/σ_min² of the orientation level.
    negated_largest, orientation_condition = _smallest_eigenvalue(
        -gram_inverse[3, 3],
        -gram_inverse[3, 4],
        -gram_inverse[3, 5],
        -gram_inverse[4, 4],
        -gram_inverse[4, 5],
        -gram_inverse[5, 5],
        3,
    )
    # Where the closed form is not accurate enough to decide (two eigenvalues close
    # together), SNS decides instead.
    accurate = max(position_condition, orientation_condition) <= _CUBIC_CONDITION
    if not (
        accurate and position_smallest >= threshold_sq and -negated_largest * threshold_sq <= 1.0
    ):
        return False
    _product(gram_inverse, task, coefficients)
    _transposed_product(jacobian, coefficients, stepped)
    # The largest K_p up to ``gain`` whose step J⁺(K_p e) stays inside the limits.
    fits = gain
    for j in range(n):
        if stepped[j] > 0.0:
            fits = min(fits, (upper[j] - q[j]) / stepped[j])
        elif stepped[j] < 0.0:
            fits = min(fits, (lower[j] - q[j]) / stepped[j])
    if not fits >= _SHORTEST_STEP * gain:
        return False
    for j in range(n):
        stepped[j] = min(max(q[j] + fits * stepped[j], lower[j]), upper[j])
    return True


def _ik_rows(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    settings: FloatArray,
    hard: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    draw_low: FloatArray,
    draw_high: FloatArray,
    first_joint: FloatArray,
    reach: float,
    tolerances: FloatArray,
    max_iterations: int,
    restarts: int,
    targets: FloatArray,
    seeds: FloatArray,
    random_seed: np.uint64,
    q: FloatArray,
    errors: FloatArray,
    counts: npt.NDArray[np.int64],
    success: npt.NDArray[np.bool_],
) -> None:
    """:func:`_ik_kernel` over the rows of ``targets``; row i seeded ``random_seed + i``.

    Compiled twice: :func:`_ik_batch_kernel` spreads the rows over the cores, and
    :func:`_ik_rows_kernel` runs them in this thread, which saves a single solve the
    start of the thread pool.
    """
    for i in numba.prange(targets.shape[0]):
        success[i] = _ik_kernel(
            placements,
            axes,
            tool,
            settings,
            hard,
            lower,
            upper,
            draw_low,
            draw_high,
            first_joint,
            reach,
            tolerances,
            max_iterations,
            restarts,
            targets[i],
            seeds[i],
            random_seed + np.uint64(i),
            q[i],
            errors[i],
            counts[i],
        )


_ik_batch_kernel = parallel_jit(_ik_rows)
_ik_rows_kernel = jit(_ik_rows)
