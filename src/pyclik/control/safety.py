"""What the ROS outer loop refuses to send or to believe, and what it does instead.

The controller node (:mod:`pyclik.ros.controller`) applies these, in this order, every
cycle; they are pure Python so that they can be tested without ROS:

- **Feedback** (:class:`JointStateReader`): a ``sensor_msgs/JointState`` is mapped to the
  chain's joints by name; extra joints are ignored, a missing joint, a non-finite position
  or one beyond a position limit by more than a margin rejects the whole message
  (:class:`~pyclik.errors.SafetyError`). A rejected message does not count as fresh.
- **Stale feedback** (:class:`StaleWatchdog`): no accepted joint state received for
  ``timeout`` seconds makes the node abort the running motion and hold the last commanded
  reference (no step); it says so in its log and on its status topic.
- **Commands** (:class:`CommandLimiter`): the joint velocity is scaled down as a whole
  so that every ``|θ̇_i| ≤ v_max,i`` (scaling the whole vector keeps its direction, so
  the tool stays on its path and falls behind in time instead of leaving it), and the
  integrated reference is clamped to ``[lower, upper]``. With a hard-limit solver
  (``solver="sns"``, its box taken at the reference) θ̇ is inside these limits already,
  so this is a last-resort check that should never act; :attr:`LimitedCommand.acted`
  says when it did.
- **Start** (:func:`check_start`): a motion whose start pose is farther from the measured
  tool pose than a position or angle tolerance is refused; it is not blended in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pyclik._validation import as_non_negative, as_positive
from pyclik.errors import SafetyError
from pyclik.geometry.rotations import geodesic_angle
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import Pose, forward_kinematics
from pyclik.typing import FloatArray

DEFAULT_FEEDBACK_MARGIN = 0.05
"""How far past a position limit [rad] a measured joint may be before it is rejected."""

CLAMP_TOLERANCE = 1e-9
"""Largest change [rad] of a reference by :meth:`CommandLimiter.limit` that does not count
as acting: a box bound met exactly can come out a few ulps past it (1e-15 rad here), and the
limiter corrects that silently. The stress suite's properties allow the same 1e-9."""


class JointStateReader:
    """Picks the positions of ``joint_names`` out of joint-state messages, checking them.

    Args:
        joint_names: The joints to read, in command order.
        lower: Lower position limits [rad], (n,); ``-inf`` where unlimited.
        upper: Upper position limits [rad], (n,); ``+inf`` where unlimited.
        margin: Accepted excess over a limit [rad], for sensor noise and servo overshoot.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        lower: FloatArray,
        upper: FloatArray,
        margin: float = DEFAULT_FEEDBACK_MARGIN,
    ) -> None:
        self.joint_names = tuple(joint_names)
        margin = as_non_negative("feedback margin [rad]", margin)
        self._low = np.asarray(lower, dtype=np.float64) - margin
        self._high = np.asarray(upper, dtype=np.float64) + margin
        self._order: tuple[tuple[str, ...], npt.NDArray[np.intp]] | None = None

    def read(self, names: Sequence[str], positions: Sequence[float] | FloatArray) -> FloatArray:
        """Return the positions [rad] of :attr:`joint_names`, (n,), from one message.

        Args:
            names: The message's joint names.
            positions: The message's positions [rad], one per name.

        Raises:
            SafetyError: Names and positions differ in length, a joint is missing, a position
                is not finite or beyond a limit by more than the margin.
        """
        names = tuple(names)
        if len(names) != len(positions):
            raise SafetyError(
                f"joint state: expected one position per name, got {len(names)} names and "
                f"{len(positions)} positions"
            )
        if self._order is None or self._order[0] != names:
            index = {name: i for i, name in enumerate(names)}
            missing = [name for name in self.joint_names if name not in index]
            if missing:
                raise SafetyError(
                    f"joint state: missing joint(s) {', '.join(missing)}; expected all of "
                    f"{', '.join(self.joint_names)}, got {', '.join(names) or 'none'}"
                )
            self._order = (names, np.array([index[name] for name in self.joint_names]))
        q: FloatArray = np.asarray(positions, dtype=np.float64)[self._order[1]]
        bad = ~np.isfinite(q) | (q < self._low) | (q > self._high)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise SafetyError(
                f"joint state: {self.joint_names[j]} = {q[j]} rad rejected; expected a finite "
                f"value in [{self._low[j]:g}, {self._high[j]:g}] rad (limits ± margin)"
            )
        return q


class StaleWatchdog:
    """Says when the newest accepted measurement is older than ``timeout``.

    The age is that of the feedback: now minus the time the newest accepted measurement
    was received, not minus the time it was processed, so a message that waited in a
    queue counts as old as it is.

    Args:
        timeout: Largest accepted age of the last measurement [s].
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = as_positive("stale timeout [s]", timeout)
        self._last = -math.inf

    def feed(self, received: float) -> None:
        """Record an accepted measurement received at ``received`` [s]."""
        self._last = max(self._last, received)

    def age(self, now: float) -> float:
        """Time since the last accepted measurement [s]; ``inf`` if there was none."""
        return now - self._last

    def is_stale(self, now: float) -> bool:
        """Whether the last accepted measurement is older than the timeout (or missing)."""
        return self.age(now) > self.timeout


@dataclass(frozen=True, eq=False)
class LimitedCommand:
    """A command after :meth:`CommandLimiter.limit`.

    Attributes:
        reference: The new joint reference [rad], (n,), inside the position limits.
        velocity: The velocity actually applied, ``(reference − previous) / dt`` [rad/s].
        velocity_scale: The factor applied to the requested velocity, in (0, 1].
        clamped: Names of the joints whose reference was clamped to a position limit.
        acted: Whether the limits moved the reference by more than
            :data:`CLAMP_TOLERANCE` from ``previous + θ̇ dt``.
    """

    reference: FloatArray
    velocity: FloatArray
    velocity_scale: float
    clamped: tuple[str, ...]
    acted: bool


class CommandLimiter:
    """Integrates ``q_ref += θ̇ dt`` within the chain's velocity and position limits.

    Args:
        chain: The arm; its ``velocity_limits``, ``lower`` and ``upper`` are enforced.
    """

    def __init__(self, chain: SerialChain) -> None:
        self.joint_names = chain.joint_names
        self.lower = chain.lower
        self.upper = chain.upper
        self.velocity_limits = chain.velocity_limits

    def limit(self, reference: FloatArray, velocity: FloatArray, dt: float) -> LimitedCommand:
        """Scale ``velocity`` [rad/s] into the limits, integrate it for ``dt`` [s], clamp.

        The whole vector is scaled by ``min(1, min_i v_max,i / |θ̇_i|)``, which keeps its
        direction in joint space. The reference never moves faster than ``v_max``: one that
        starts past a position limit moves back towards it at ``v_max``, never outwards.

        Args:
            reference: The current reference [rad], (n,).
            velocity: The requested θ̇ [rad/s], (n,).
            dt: Integration step [s], > 0.
        """
        speed = np.abs(velocity)
        over = speed > self.velocity_limits
        scale = float(np.min(self.velocity_limits[over] / speed[over])) if np.any(over) else 1.0
        wanted = reference + (scale * dt) * velocity
        # The reachable band [ref − v_max dt, ref + v_max dt] meets [lower, upper] unless the
        # reference starts past a limit (the arm measured there, within the feedback
        # margin): then it comes back at the speed limit rather than jumping inside.
        step = self.velocity_limits * dt
        low = np.maximum(self.lower, reference - step)
        high = np.minimum(self.upper, reference + step)
        new_reference = np.clip(wanted, np.minimum(low, high), np.maximum(low, high))
        moved = np.abs(new_reference - (reference + dt * velocity)) > CLAMP_TOLERANCE
        clamped = tuple(
            name
            for name, w, r, m in zip(self.joint_names, wanted, new_reference, moved, strict=True)
            if w != r and m
        )
        velocity_out = (new_reference - reference) / dt
        return LimitedCommand(new_reference, velocity_out, scale, clamped, bool(np.any(moved)))


def check_start(
    chain: SerialChain,
    q: FloatArray,
    start: Pose,
    position_tolerance: float,
    angle_tolerance: float,
) -> Pose:
    """Refuse a motion whose start pose is far from the measured tool pose.

    Args:
        chain: The arm.
        q: Measured joint positions [rad], (n,).
        start: The motion's start pose.
        position_tolerance: Largest accepted distance [m].
        angle_tolerance: Largest accepted geodesic angle ``‖log(R_sᵀ R)‖`` [rad].

    Returns:
        The measured tool pose.

    Raises:
        SafetyError: Naming the arm, both poses' distance and angle and the tolerances.
    """
    measured = forward_kinematics(chain, q)
    check_start_pose(chain.name, "tool", measured, start, position_tolerance, angle_tolerance)
    return measured


def check_start_pose(
    what: str,
    frame: str,
    measured: Pose,
    start: Pose,
    position_tolerance: float,
    angle_tolerance: float,
) -> None:
    """Refuse a motion whose start pose is far from the measured pose of a frame.

    Args:
        what: The arm or task, first in the message.
        frame: The frame in words (``tool``, ``frame 'box'``).
        measured: The frame's measured pose.
        start: The motion's start pose.
        position_tolerance: Largest accepted distance [m].
        angle_tolerance: Largest accepted geodesic angle ``‖log(R_sᵀ R)‖`` [rad].

    Raises:
        SafetyError: Naming ``what``, both poses' distance and angle and the tolerances.
    """
    distance = float(np.linalg.norm(start.position - measured.position))
    angle = geodesic_angle(start.rotation, measured.rotation)
    if distance > position_tolerance or angle > angle_tolerance:
        raise SafetyError(
            f"{what}: the motion's start {np.round(start.position, 4).tolist()} m "
            f"is {distance:.4f} m and {angle:.4f} rad from the measured {frame} pose "
            f"{np.round(measured.position, 4).tolist()} m; expected within "
            f"{position_tolerance:g} m and {angle_tolerance:g} rad (move the arm there first, "
            "or start the motion with 'start: current')"
        )
