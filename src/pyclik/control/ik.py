"""Positional inverse kinematics to convergence: a projected damped Newton step.

Each iteration solves ``J Δq = X_d − X`` (eq. 6 with ``V_d = 0``, K_p = 1 [1/s] and period
``dt = 1`` s) on the pose error, whose orientation part is the log map ``log(R_d Rᵀ)``, by
a Levenberg–Marquardt step ``Δq = Jᵀ(J Jᵀ + λI)⁻¹ K_p e`` whose damping λ follows the pose
error (Sugihara 2011, :func:`_projected_damped_step`), projected into the limits: a joint
at a limit whose step points out of it is held there and the others are solved again, and
the step is shortened to fit the limits (down to a tenth, else clipped joint by joint).
K_p is lowered where the pose error is large (a step is trusted for 1 m and 2 rad). Every
iterate is clipped into the limits (which only removes the rounding of ``q + Δq``), so
every iterate is inside them. A step costs one or two 6 × 6 Cholesky solves, about 1 µs
with the kinematics on a 7-joint arm.

The SNS step (:func:`pyclik.control.compiled.hard_clik_step`) is not taken: where the
projected step stalls, one SNS call costs about ten projected steps and rescues fewer
attempts than one more projected step does (docs/design/ik.md has the measurements behind
this module's constants).

An attempt stops when both errors are below their tolerances (success), after
``max_iterations`` steps, or after :data:`_STALL_ITERATIONS` steps in a row without
progress; then the solver restarts from a configuration drawn uniformly inside the limits
(``[−π, π]`` for an unlimited joint), up to ``restarts`` times. The draws come from
SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators", OOPSLA
2014) seeded per target, so a batch gives the same answers as one solve at a time,
whatever the number of threads.

A target farther from the first joint than :attr:`SerialChain.reach
<pyclik.robot.chain.SerialChain.reach>` is unreachable in every configuration: the solver
reports failure at once, with the seed and its errors.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Any, cast

import numba
import numpy as np
import numpy.typing as npt

from pyclik._jit import inline_jit, jit, parallel_jit
from pyclik._validation import as_kernel_array, as_positive, precision_of
from pyclik.cluster import ChunkProgress, Executor, chunk_ranges
from pyclik.control.compiled import (
    forward_kinematics,
    geometric_jacobian,
    so3_log_of_product,
)
from pyclik.control.compiled_sns import _cholesky, _cholesky_solve, all_finite
from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.geometry.rotations import project_to_so3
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

DEFAULT_DAMPING_SQ = 1e-9
"""The floor w̄_N of the damped step's λ (:func:`_projected_damped_step`). A damped step
corrects only ``σ²/(σ² + λ)`` of the error along a direction of singular value σ, so
near a singular solution a larger floor slows the last steps until the attempt stalls
(targets whose solutions have σ_min ≈ 1e-4 fail every restart with 1e-6). Far from a
solution the error term of λ damps the step instead."""

TARGET_ROTATION_TOLERANCE = 1e-9
"""Largest accepted ``max|RᵀR − I|`` of a target's rotation: it is projected onto SO(3),
which must not move it by more than a tiny fraction of the angle tolerance."""

LOW_PRECISION_TOLERANCE = 64.0
"""A target of a lower float precision (float32) is accepted to this many of its machine
epsilons of ``max|RᵀR − I|`` (float32: 7.6e-6), a few roundings of its own arithmetic."""

_UNLIMITED_SPAN = math.pi
"""Restarts draw an unlimited revolute joint from ``[−π, π]`` [rad]: one full turn."""

_MAX_POSITION_STEP = 1.0
"""Largest position error [m] one step corrects in full; a larger one is scaled to it.
Large enough that attempts from afar do not creep and get abandoned as stalled."""

_MAX_ANGLE_STEP = 2.0
"""Largest rotation error [rad] one step corrects in full."""

_ANGLE_LENGTH = 0.1
"""Metres per radian in the progress measure ``‖p_d − p‖ + this·‖log(R_d Rᵀ)‖`` [m]."""

_PROGRESS = 0.98
"""A step makes progress when the measure falls below this fraction of its best so far."""

_SHORTEST_STEP = 0.1
"""Where the projected step leaves the limits, the solver shortens it down to this fraction
of the full step, and beyond that clips it joint by joint into the limits instead."""

_ERROR_DAMPING = 0.02
"""λ = this · eᵀe + w̄_N in the damped step: Sugihara's rule (λ = ½ eᵀe + w̄_N) with the
error term a 25th of his, whose full term damps far steps so much that attempts stall and
restart; a 25th takes the fewest steps per solve of the fractions tried."""

_CENTRING_GAIN = 0.6
"""k of the null-space term ``(I − J⁺J) k (q_mid − q)`` added to the damped step while the
position error is above :data:`_CENTRING_RADIUS`, on joints with both limits finite of a
redundant arm: the gradient projection of the paper's joint-limit objective (Liégeois
1977), which keeps the arm off its limits, where attempts stall, so more first attempts
converge. Only on redundant arms: a 6-joint arm has no null space, and there the damped
term pulls the arm off near-singular solutions."""

_TASK_SIZE = 6
"""Rows of the pose task; an arm with more joints is redundant."""

_CENTRING_RADIUS = 0.01
"""Position error [m] below which the null-space term stops, so that it does not slow the
last, Gauss–Newton steps (``J⁺`` is damped, so the term is not exactly in the null space).
It also stops for the rest of an attempt at its first step without progress, since it
may be what holds the attempt (a solution near a limit). And it is used on every other
attempt only (the first, the third, …), because it steers away from some solutions (an
elbow almost straight), which the attempts without it still reach."""

_STALL_ITERATIONS = 3
"""Steps in a row without progress before the attempt is abandoned for a restart."""

_REACH_MARGIN = 1e-9
"""Relative slack on :attr:`SerialChain.reach` before a target counts as out of reach."""

_UNIT = 1.0 / 9007199254740992.0
"""``2⁻⁵³``: a 53-bit integer times this is a uniform double in [0, 1)."""


class IkResult:
    """The answer of :func:`solve_ik` for one target.

    A view of the kernel's output vector (the joint positions, then :class:`_Output`): each
    attribute is read from it when asked, which spares a solve the conversion of six fields
    it may never read (a frozen dataclass of them would be a sixth of a solve's time).
    """

    __slots__ = ("_dof", "_status", "_values")

    def __init__(self, values: FloatArray, dof: int, status: int) -> None:
        self._values = values
        self._dof = dof
        self._status = status

    @property
    def q(self) -> FloatArray:
        """Joint positions [rad], (n,), always inside the chain's limits.

        The solution when :attr:`success`, else the last iterate of the last attempt (the
        seed when the target is out of reach).
        """
        return self._values[: self._dof]

    @property
    def success(self) -> bool:
        """Whether both errors of :attr:`q` are within their tolerances."""
        return self._status == _SOLVED

    @property
    def position_error(self) -> float:
        """``‖p_d − p(q)‖`` [m]."""
        return float(self._values[self._dof + _Output.POSITION_ERROR])

    @property
    def angle_error(self) -> float:
        """``‖log(R_d R(q)ᵀ)‖`` [rad]."""
        return float(self._values[self._dof + _Output.ANGLE_ERROR])

    @property
    def iterations(self) -> int:
        """Steps taken over all attempts."""
        return int(self._values[self._dof + _Output.ITERATIONS])

    @property
    def restarts(self) -> int:
        """Random restarts taken (0 where the seeded attempt converged)."""
        return int(self._values[self._dof + _Output.RESTARTS])

    def __repr__(self) -> str:
        return (
            f"IkResult(q={self.q.tolist()}, success={self.success}, "
            f"position_error={self.position_error:.3g}, angle_error={self.angle_error:.3g}, "
            f"iterations={self.iterations}, restarts={self.restarts})"
        )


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
        dof = self.q.shape[1]
        values = np.empty(dof + _OUTPUT_SIZE)
        values[:dof] = self.q[index]
        values[dof + _Output.POSITION_ERROR] = self.position_error[index]
        values[dof + _Output.ANGLE_ERROR] = self.angle_error[index]
        values[dof + _Output.ITERATIONS] = self.iterations[index]
        values[dof + _Output.RESTARTS] = self.restarts[index]
        return IkResult(values, dof, _SOLVED if self.success[index] else _FAILED)


class IkSolver:
    """Positional IK for one chain with fixed settings; build once, solve many times.

    The chain, its limits and the settings are packed once into one vector
    (:func:`_pack_ik_constants`), so that a solve passes the compiled kernel four arrays and
    a seed rather than twenty arguments (about 60 ns each to pass from Python); the
    kernel checks the target's and seed's values, Python only their shapes.

    Args:
        chain: The arm; its position limits bound every iterate.
        position_tolerance: Largest accepted position error [m].
        angle_tolerance: Largest accepted rotation error [rad].
        max_iterations: Steps per attempt.
        restarts: Random restarts after the first attempt.
        damping_sq: The floor w̄_N of the damped step's λ, > 0.

    Raises:
        InvalidInputError: A chain that is not a :class:`SerialChain`, a non-positive
            tolerance or damping, or a count below its least value.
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
    ) -> None:
        if not isinstance(chain, SerialChain):
            raise InvalidInputError(f"chain: expected a SerialChain, got {type(chain).__name__}")
        self.chain = chain
        self.tolerances = np.array(
            [
                as_positive("position_tolerance [m]", position_tolerance),
                as_positive("angle_tolerance [rad]", angle_tolerance),
            ]
        )
        self.max_iterations = _as_count("max_iterations", max_iterations, 1)
        self.restarts = _as_count("restarts", restarts, 0)
        self.constants = _pack_ik_constants(
            chain,
            self.tolerances,
            self.max_iterations,
            self.restarts,
            as_positive("damping_sq", damping_sq),
        )
        """The chain, limits and settings as the kernels take them (:func:`_pack_ik_constants`)."""
        self._dof = chain.dof
        self._seed_shape = (chain.dof,)
        self._output_size = chain.dof + _OUTPUT_SIZE
        self._no_seed = np.empty(0)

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
        pose = _as_targets("target_pose", target_pose)
        start = self._no_seed if seed is None else _as_float("seed [rad]", seed)
        # The shapes here, the values in the kernel (which returns a _BAD_* status for a
        # target or seed it refuses before taking a step): named by the batch's checks.
        if pose.shape != (4, 4) or (seed is not None and start.shape != self._seed_shape):
            self._check_batch(pose[None], None if seed is None else start[None], single=True)
        values = np.empty(self._output_size)
        status = _ik_kernel(
            self.constants, pose, start, np.uint64(_as_seed_number(random_seed)), values
        )
        if status >= _BAD_INPUT:
            self._check_batch(pose[None], None if seed is None else start[None], single=True)
        return IkResult(values, self._dof, status)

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
        poses = _as_targets("targets", targets)
        starts = None if seeds is None else _as_float("seeds [rad]", seeds)
        self._check_batch(poses, starts, single=False)
        count = poses.shape[0]
        values = np.empty((count, self._output_size))
        status = np.empty(count, dtype=np.int64)
        _ik_batch_kernel(
            self.constants,
            poses,
            np.empty((count, 0)) if starts is None else starts,
            np.uint64(_as_seed_number(random_seed)),
            values,
            status,
        )
        n = self._dof
        return IkBatchResult(
            q=np.ascontiguousarray(values[:, :n]),
            success=status == _SOLVED,
            position_error=values[:, n + _Output.POSITION_ERROR],
            angle_error=values[:, n + _Output.ANGLE_ERROR],
            iterations=values[:, n + _Output.ITERATIONS].astype(np.int64),
            restarts=values[:, n + _Output.RESTARTS].astype(np.int64),
        )

    def _check_batch(self, poses: FloatArray, seeds: FloatArray | None, *, single: bool) -> None:
        """Raise on bad targets or seeds, named as the calling method names them."""
        names = ("target_pose", "seed") if single else ("targets", "seeds")
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            shape = poses.shape[1:] if single else poses.shape
            wanted = "(4, 4)" if single else "(m, 4, 4)"
            raise InvalidInputError(
                f"{names[0]}: expected shape {wanted} for {self.chain.name}, got shape {shape}"
            )
        self._check_targets(poses, names[0], single)
        if seeds is not None:
            self._check_seeds(seeds, poses.shape[0], names[1], single)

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


def _pack_ik_constants(
    chain: SerialChain,
    tolerances: FloatArray,
    max_iterations: int,
    restarts: int,
    damping_floor: float,
) -> FloatArray:
    """Everything a solve needs that is fixed per solver, as one vector.

    :class:`_Head` (the reach [m] with :data:`_REACH_MARGIN`, both tolerances, both counts,
    the damping floor), the restarts' draw range (:func:`_draw_range`, n each), the first
    joint's origin [m] (3), the limits' midpoints and each joint's centring gain (n each:
    :data:`_CENTRING_GAIN` where both limits are finite on a redundant arm, else 0 with
    midpoint 0), then the
    chain's placements (16 n), kernel axes (4 n), tool (16) and position limits (n each):
    one argument where seventeen cost about 60 ns each to pass from Python
    (:func:`_unpack_ik_constants` takes it apart).
    """
    draw_low, draw_high = _draw_range(chain)
    # Only a redundant arm has a null space to move in; without one, the damped term
    # would pull the arm off its task towards the midpoints.
    bounded = np.isfinite(chain.lower) & np.isfinite(chain.upper) & (chain.dof > _TASK_SIZE)
    centre = np.zeros(chain.dof)
    centre[bounded] = 0.5 * (chain.lower[bounded] + chain.upper[bounded])
    head = np.empty(_HEAD_SIZE)
    head[_Head.REACH] = chain.reach * (1.0 + _REACH_MARGIN)
    head[_Head.POSITION_TOLERANCE] = tolerances[0]
    head[_Head.ANGLE_TOLERANCE] = tolerances[1]
    head[_Head.MAX_ITERATIONS] = max_iterations
    head[_Head.RESTARTS] = restarts
    head[_Head.DAMPING_FLOOR] = damping_floor
    return np.concatenate(
        [
            head,
            draw_low,
            draw_high,
            chain.first_joint_position,
            centre,
            np.where(bounded, _CENTRING_GAIN, 0.0),
            np.ravel(chain.placements),
            np.ravel(chain.kernel_axes),
            np.ravel(chain.tool),
            chain.lower,
            chain.upper,
        ]
    )


def _as_float(name: str, value: object) -> FloatArray:
    """``value`` as the kernels take it (:func:`~pyclik._validation.as_kernel_array`).

    Any shape: the callers name a wrong one. Complex or non-numeric is refused.
    """
    try:
        ndim = np.ndim(cast(Any, value))
    except ValueError:  # ragged: as_kernel_array says so
        ndim = 1
    return as_kernel_array(name, value, (None,) * ndim)


def _as_targets(name: str, value: object) -> FloatArray:
    """Target poses as float64, a lower precision's rotations checked at it and projected.

    A float32 rotation is orthonormal only to float32's precision (about 1e-7), far above
    :data:`TARGET_ROTATION_TOLERANCE`: it is checked at :data:`LOW_PRECISION_TOLERANCE`
    times its machine epsilon instead, then projected onto SO(3) in float64.

    Raises:
        NotARotationError: A rotation not orthonormal at its own precision.
    """
    poses = _as_float(name, value)
    epsilon = precision_of(value)
    if epsilon <= np.finfo(np.float64).eps or poses.shape[-2:] != (4, 4):
        return poses
    tolerance = max(TARGET_ROTATION_TOLERANCE, LOW_PRECISION_TOLERANCE * epsilon)
    rotations = poses.reshape(-1, 4, 4)[:, :3, :3]
    for index, rotation in enumerate(rotations):
        if not np.all(np.isfinite(rotation)):
            continue  # named by the kernel's checks
        deviation = float(np.max(np.abs(rotation.T @ rotation - np.eye(3))))
        if deviation > tolerance:
            label = name if poses.ndim == 2 else f"{name}[{index}]"
            raise NotARotationError(
                f"{label}: expected a rotation matrix at {np.asarray(value).dtype}'s precision "
                f"(max|RᵀR − I| <= {tolerance:.3g}), got max|RᵀR − I| = {deviation:.3g}"
            )
        rotations[index] = project_to_so3(rotation)
    return poses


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
) -> IkSolver:
    return IkSolver(
        chain,
        position_tolerance=position_tolerance,
        angle_tolerance=angle_tolerance,
        max_iterations=max_iterations,
        restarts=restarts,
        damping_sq=damping_sq,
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
    )
    return solver.solve(target_pose, seed, random_seed=random_seed)


IK_CHUNK_TARGETS = 10_000
"""Targets per chunk when :func:`solve_ik_batch` hands its targets to an executor."""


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
    executor: Executor | None = None,
    chunk_targets: int = IK_CHUNK_TARGETS,
    progress: ChunkProgress | None = None,
) -> IkBatchResult:
    """:meth:`IkSolver.solve_batch` through a solver kept as :func:`solve_ik` keeps it.

    With an ``executor`` (:mod:`pyclik.cluster`), the targets go to it in chunks of
    ``chunk_targets``, each chunk a compiled batch whose target i keeps the random seed
    ``random_seed + i`` it has in one batch: the answers are the same bit for bit, in this
    process or over a cluster.

    Args:
        chain: The arm.
        targets: Desired tool poses, (m, 4, 4).
        seeds: Starts [rad], (m, n), or None for random ones.
        position_tolerance: Largest accepted position error [m].
        angle_tolerance: Largest accepted rotation error [rad].
        max_iterations: Steps per attempt.
        restarts: Random restarts after the first attempt.
        random_seed: Seed of target 0's draws; target i uses ``random_seed + i``.
        damping_sq: The floor w̄_N of the damped step's λ, > 0.
        executor: Where the chunks run; None: one batch in this process.
        chunk_targets: Targets per chunk given to ``executor``.
        progress: Called with (chunks done, chunks) as each chunk finishes.

    Raises:
        InvalidInputError: As :class:`IkSolver` and :meth:`IkSolver.solve_batch`, or a
            ``chunk_targets`` below 1.
        NotARotationError: As :meth:`IkSolver.solve_batch`.
        ClusterError: The executor lost a chunk (:class:`~pyclik.cluster.RayExecutor`).
    """
    settings = (position_tolerance, angle_tolerance, max_iterations, restarts, damping_sq)
    solver = _solver(chain, *settings)
    if executor is None:
        return solver.solve_batch(targets, seeds, random_seed=random_seed)
    poses = _as_targets("targets", targets)
    starts = None if seeds is None else _as_float("seeds [rad]", seeds)
    # Checked whole here, so that an error names the row of ``targets``, not of a chunk.
    solver._check_batch(poses, starts, single=False)
    first = _as_seed_number(random_seed)
    ranges = chunk_ranges(poses.shape[0], chunk_targets, "chunk_targets")
    if not ranges:
        return solver.solve_batch(poses, starts, random_seed=first)
    chunks = [
        (
            chain,
            settings,
            poses[rows.start : rows.stop],
            None if starts is None else starts[rows.start : rows.stop],
            (first + rows.start) % (1 << 64),
        )
        for rows in ranges
    ]
    parts = executor.map(_solve_chunk, chunks, progress=progress)
    return IkBatchResult(
        *(np.concatenate([getattr(part, f.name) for part in parts]) for f in fields(IkBatchResult))
    )


def _solve_chunk(
    chain: SerialChain,
    settings: tuple[float, float, int, int, float],
    poses: FloatArray,
    starts: FloatArray | None,
    random_seed: int,
) -> IkBatchResult:
    """One chunk of :func:`solve_ik_batch`, on whichever process the executor chose."""
    return _solver(chain, *settings).solve_batch(poses, starts, random_seed=random_seed)


_FAILED = 0
"""Status of a solve that ran out of attempts (or whose target is out of reach)."""

_SOLVED = 1
"""Status of a solve within both tolerances."""

_TARGET_OK = 0
_TARGET_NOT_FINITE = 2
_TARGET_LAST_ROW = 3
_TARGET_NOT_A_ROTATION = 4
_SEED_NOT_FINITE = 5

_BAD_INPUT = _TARGET_NOT_FINITE
"""Statuses from this one up: the kernel refused the target or seed before any step."""


class _Output(IntEnum):
    """Layout of a solve's output vector after its n joint positions."""

    POSITION_ERROR = 0
    ANGLE_ERROR = 1
    ITERATIONS = 2
    RESTARTS = 3


_OUTPUT_SIZE = len(_Output)


class _Head(IntEnum):
    """Layout of the scalars that open :func:`_pack_ik_constants`."""

    REACH = 0
    POSITION_TOLERANCE = 1
    ANGLE_TOLERANCE = 2
    MAX_ITERATIONS = 3
    RESTARTS = 4
    DAMPING_FLOOR = 5


_HEAD_SIZE = len(_Head)


@inline_jit
def _target_problem(pose: FloatArray, tolerance: float) -> int:
    """``_TARGET_OK``, or why ``pose`` is not a finite ``[R p; 0 0 0 1]`` with R a rotation."""
    for a in range(4):
        for b in range(4):
            if not math.isfinite(pose[a, b]):
                return _TARGET_NOT_FINITE
    if pose[3, 0] != 0.0 or pose[3, 1] != 0.0 or pose[3, 2] != 0.0 or pose[3, 3] != 1.0:
        return _TARGET_LAST_ROW
    for a in range(3):
        for b in range(3):
            dot = pose[0, a] * pose[0, b] + pose[1, a] * pose[1, b] + pose[2, a] * pose[2, b]
            if abs(dot - (1.0 if a == b else 0.0)) > tolerance:
                return _TARGET_NOT_A_ROTATION
    determinant = (
        pose[0, 0] * (pose[1, 1] * pose[2, 2] - pose[1, 2] * pose[2, 1])
        - pose[0, 1] * (pose[1, 0] * pose[2, 2] - pose[1, 2] * pose[2, 0])
        + pose[0, 2] * (pose[1, 0] * pose[2, 1] - pose[1, 1] * pose[2, 0])
    )
    if determinant <= 0.0:
        return _TARGET_NOT_A_ROTATION
    return _TARGET_OK


@jit
def _bad_target(poses: FloatArray, tolerance: float) -> tuple[int, int]:
    """The first pose :func:`_target_problem` refuses.

    Returns:
        Its index and the problem (``_TARGET_*``), or ``(-1, _TARGET_OK)``.
    """
    for index in range(poses.shape[0]):
        problem = _target_problem(poses[index], tolerance)
        if problem != _TARGET_OK:
            return index, problem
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
    constants: FloatArray,
    target: FloatArray,
    seed: FloatArray,
    random_seed: np.uint64,
    out: FloatArray,
) -> int:
    """Iterate the projected damped step from ``seed`` until the pose is reached.

    Args:
        constants: From :func:`_pack_ik_constants`.
        target: Desired tool pose, (4, 4); refused unless :func:`_target_problem` accepts it.
        seed: Start [rad], (n,), clipped into the limits, refused unless finite; or (0,)
            for a random start.
        random_seed: Seed of the draws.
        out: Output joint positions [rad], (n,), then :class:`_Output`.

    Returns:
        ``_SOLVED``, ``_FAILED``, or the ``_TARGET_*`` or ``_SEED_NOT_FINITE`` problem
        that made it refuse the input (``out`` then holds nothing).
    """
    n = out.shape[0] - _OUTPUT_SIZE
    problem = _target_problem(target, TARGET_ROTATION_TOLERANCE)
    if problem != _TARGET_OK:
        return problem
    if seed.shape[0] != 0 and not all_finite(seed):
        return _SEED_NOT_FINITE
    (
        head,
        draw_low,
        draw_high,
        first_joint,
        centre,
        centring,
        placements,
        axes,
        tool,
        lower,
        upper,
    ) = _unpack_ik_constants(constants, n)
    position_tolerance = head[_Head.POSITION_TOLERANCE]
    angle_tolerance = head[_Head.ANGLE_TOLERANCE]
    damping_floor = head[_Head.DAMPING_FLOOR]
    q = out[:n]
    results = out[n:]
    state = np.empty(1, dtype=np.uint64)
    state[0] = random_seed
    for j in range(n):
        if seed.shape[0] == 0:
            q[j] = draw_low[j] + (draw_high[j] - draw_low[j]) * _next_uniform(state)
        else:
            q[j] = min(max(seed[j], lower[j]), upper[j])
    desired_rotation = np.ascontiguousarray(target[:3, :3])
    stepped = np.empty(n)
    frames = np.empty((n + 1, 3, 4))
    jacobian = np.empty((6, n))
    error = np.empty(6)
    gram = np.empty((6, 6))
    factor = np.zeros((6, 6))
    coefficients = np.empty(6)
    locked = np.zeros(n, dtype=np.bool_)
    centring_step = np.empty(n)
    distance = 0.0
    for a in range(3):
        distance += (target[a, 3] - first_joint[a]) ** 2
    out_of_reach = math.sqrt(distance) > head[_Head.REACH] + position_tolerance
    max_iterations = int(head[_Head.MAX_ITERATIONS])
    steps = 0
    for attempt in range(int(head[_Head.RESTARTS]) + 1):
        if attempt > 0:
            for j in range(n):
                q[j] = draw_low[j] + (draw_high[j] - draw_low[j]) * _next_uniform(state)
        best = math.inf
        stalled = 0
        # The null-space term until the attempt first stalls, since it may be what holds
        # it; and on every other attempt only, since some solutions it never reaches.
        centring_on = attempt % 2 == 0
        for iteration in range(max_iterations + 1):
            forward_kinematics(placements, axes, tool, q, frames)
            so3_log_of_product(desired_rotation, frames[n, :, :3], error[3:])
            for a in range(3):
                error[a] = target[a, 3] - frames[n, a, 3]
            position_error = math.sqrt(error[0] ** 2 + error[1] ** 2 + error[2] ** 2)
            angle_error = math.sqrt(error[3] ** 2 + error[4] ** 2 + error[5] ** 2)
            results[_Output.POSITION_ERROR] = position_error
            results[_Output.ANGLE_ERROR] = angle_error
            results[_Output.ITERATIONS] = steps
            results[_Output.RESTARTS] = attempt
            if position_error <= position_tolerance and angle_error <= angle_tolerance:
                return _SOLVED
            if out_of_reach or iteration == max_iterations:
                break
            progress = position_error + _ANGLE_LENGTH * angle_error
            if progress < _PROGRESS * best:
                best = progress
                stalled = 0
            else:
                stalled += 1
                centring_on = False
                if stalled >= _STALL_ITERATIONS:
                    break
            # The Newton step is trusted within a bounded pose change: K_p is scaled down.
            gain = min(1.0, _MAX_POSITION_STEP / position_error, _MAX_ANGLE_STEP / angle_error)
            geometric_jacobian(frames, axes, jacobian)
            steps += 1
            if not _projected_damped_step(
                jacobian,
                error,
                gain,
                damping_floor,
                q,
                lower,
                upper,
                centre,
                centring,
                centring_on and position_error > _CENTRING_RADIUS,
                gram,
                factor,
                coefficients,
                locked,
                centring_step,
                stepped,
            ):
                break  # a non-finite Jacobian: no step from here
            q[:] = stepped
        if out_of_reach:
            return _FAILED
    # On failure q is the last iterate, whose errors are in ``results``.
    return _FAILED


@inline_jit
def _unpack_ik_constants(
    constants: FloatArray, n: int
) -> tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
]:
    """Views of :func:`_pack_ik_constants`.

    Returns:
        The head (:class:`_Head`), the draws' low and high ends, the first joint's origin,
        the limits' midpoints, the centring gains, the placements, axes, tool, lower and
        upper limits.
    """
    head = constants[:_HEAD_SIZE]
    offset = _HEAD_SIZE
    draw_low = constants[offset : offset + n]
    draw_high = constants[offset + n : offset + 2 * n]
    offset += 2 * n
    first_joint = constants[offset : offset + 3]
    offset += 3
    centre = constants[offset : offset + n]
    centring = constants[offset + n : offset + 2 * n]
    offset += 2 * n
    placements = constants[offset : offset + 16 * n].reshape((n, 4, 4))
    offset += 16 * n
    axes = constants[offset : offset + 4 * n].reshape((n, 4))
    offset += 4 * n
    tool = constants[offset : offset + 16].reshape((4, 4))
    offset += 16
    lower = constants[offset : offset + n]
    upper = constants[offset + n : offset + 2 * n]
    return (
        head,
        draw_low,
        draw_high,
        first_joint,
        centre,
        centring,
        placements,
        axes,
        tool,
        lower,
        upper,
    )


@inline_jit
def _projected_damped_step(
    jacobian: FloatArray,
    task: FloatArray,
    gain: float,
    damping_floor: float,
    q: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    centre: FloatArray,
    centring: FloatArray,
    centred: bool,
    gram: FloatArray,
    factor: FloatArray,
    coefficients: FloatArray,
    locked: npt.NDArray[np.bool_],
    centring_step: FloatArray,
    stepped: FloatArray,
) -> bool:
    """The damped Newton step ``q + Jᵀ(J Jᵀ + λI)⁻¹ K_p e`` projected into the limits.

    ``task`` is ``e`` (gains 1). λ follows Sugihara's rule (Sugihara, "Solvability-
    unconcerned inverse kinematics by the Levenberg–Marquardt method", IEEE T-RO 27(5),
    2011, with W_E = I): ``λ = E + w̄_N`` with ``E`` the error's energy, here
    :data:`_ERROR_DAMPING` ``· eᵀe``, so the step is close to Gauss–Newton near a solution
    and damped far from one or near a singularity; ``w̄_N`` is ``damping_floor``.
    ``Jᵀ(J Jᵀ + λI)⁻¹`` equals Sugihara's ``(JᵀJ + λI)⁻¹Jᵀ`` and needs one 6 × 6 Cholesky
    factor. The projection is Bertsekas's projected Newton step
    ("Projected Newton methods for optimization problems with simple constraints", SIAM
    J. Control Optim. 20(2), 1982): a joint at a limit whose step points out of it is
    held there (its column leaves J) and the step is solved again for the others. Where
    ``centred``, the null-space term ``z − Jᵀ(J Jᵀ + λI)⁻¹ J z`` with
    ``z = centring ∘ (centre − q)`` on the joints not held (:data:`_CENTRING_GAIN`) is
    added, with the same factor. The result is shortened to fit the limits, or, where it
    would shrink below :data:`_SHORTEST_STEP` of itself, clipped joint by joint into them.

    Returns:
        False where ``J Jᵀ + λI`` has no Cholesky factor (a non-finite J); the caller then
        ends the attempt.
    """
    n = q.shape[0]
    energy = 0.0
    for a in range(6):
        energy += task[a] * task[a]
    damping = _ERROR_DAMPING * energy + damping_floor
    for j in range(n):
        locked[j] = False
    for _ in range(2):
        _masked_gram(jacobian, locked, gram)
        if not _cholesky(gram, damping, factor):
            return False
        _cholesky_solve(factor, task, coefficients)
        newly_locked = False
        for j in range(n):
            value = 0.0
            if not locked[j]:
                for a in range(6):
                    value += jacobian[a, j] * coefficients[a]
                value *= gain
                if (value > 0.0 and q[j] >= upper[j]) or (value < 0.0 and q[j] <= lower[j]):
                    locked[j] = True
                    newly_locked = True
                    value = 0.0
            stepped[j] = value
        if not newly_locked:
            break
    if centred:
        for j in range(n):
            centring_step[j] = 0.0 if locked[j] else centring[j] * (centre[j] - q[j])
        # coefficients = (J Jᵀ + λI)⁻¹ J z, solved in place (the task's are used up).
        for a in range(6):
            value = 0.0
            for j in range(n):
                value += jacobian[a, j] * centring_step[j]
            coefficients[a] = value
        _cholesky_solve(factor, coefficients, coefficients)
        for j in range(n):
            if not locked[j]:
                value = centring_step[j]
                for a in range(6):
                    value -= jacobian[a, j] * coefficients[a]
                stepped[j] += value
    fits = 1.0
    for j in range(n):
        if stepped[j] > 0.0:
            fits = min(fits, (upper[j] - q[j]) / stepped[j])
        elif stepped[j] < 0.0:
            fits = min(fits, (lower[j] - q[j]) / stepped[j])
    if fits < _SHORTEST_STEP:
        fits = 1.0
    for j in range(n):
        stepped[j] = min(max(q[j] + fits * stepped[j], lower[j]), upper[j])
    return True


@inline_jit
def _masked_gram(jacobian: FloatArray, locked: npt.NDArray[np.bool_], gram: FloatArray) -> None:
    """``J Jᵀ`` over the columns of the joints not ``locked``, (6, 6)."""
    n = jacobian.shape[1]
    for a in range(6):
        for c in range(a + 1):
            value = 0.0
            for j in range(n):
                if not locked[j]:
                    value += jacobian[a, j] * jacobian[c, j]
            gram[a, c] = value
            gram[c, a] = value


@parallel_jit
def _ik_batch_kernel(
    constants: FloatArray,
    targets: FloatArray,
    seeds: FloatArray,
    random_seed: np.uint64,
    out: FloatArray,
    status: npt.NDArray[np.int64],
) -> None:
    """:func:`_ik_kernel` over the rows of ``targets``, spread over the cores.

    Row i is seeded ``random_seed + i``; ``seeds`` is (m, n), or (m, 0) for random starts.
    """
    for i in numba.prange(targets.shape[0]):
        status[i] = _ik_kernel(constants, targets[i], seeds[i], random_seed + np.uint64(i), out[i])
