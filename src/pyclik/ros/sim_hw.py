"""Simulated hardware: ``pyclik ros sim-hw``, the arms' inner position loops over ROS 2.

Stands in for a ros2_control robot: it takes the references the controller node sends and
moves each joint as a :class:`~pyclik.sim.plants.FirstOrderServoPlant` (the cascaded inner
loop of Section VI), optionally after a command delay and with Gaussian measurement noise,
and publishes ``sensor_msgs/JointState`` on ``/joint_states``.

It subscribes to both command forms: ``std_msgs/Float64MultiArray`` on
``/<position_controller>/commands`` (every joint, in the order of the arms file) and
``trajectory_msgs/JointTrajectory`` on ``/<trajectory_controller>/joint_trajectory``,
whose last point is taken as the reference by joint name at once (the plant's lag stands
in for the interpolation). A command of the wrong size, with unknown joints or non-finite
values is ignored and logged.

With ``physics:=mujoco`` (``pyclik ros sim-hw --physics mujoco``) each arm is a
:class:`~pyclik.sim.mujoco_plant.MujocoPlant` instead: rigid-body dynamics at
``physics_rate_hz`` (1 kHz), each joint behind a cascaded position servo of position-loop
``bandwidth``, and ``/joint_states`` carries the joint velocities and the servo torques
(efforts) as well. The masses and inertias are the assumed ones of
:func:`~pyclik.sim.mujoco_plant.default_link_inertias`.

Parameters (``-p NAME:=VALUE``): ``arms_file``, ``rate_hz`` (500), ``bandwidth``
(30 rad/s), ``delay`` (0 s), ``noise`` (0 rad, standard deviation), ``seed`` (0),
``initial_positions`` (all zeros), ``position_controller``, ``trajectory_controller``,
``joint_states_topic``, ``physics`` (``servo`` or ``mujoco``); with ``physics:=mujoco``
only: ``physics_rate_hz`` (1000 Hz), ``velocity_bandwidth`` (200 rad/s),
``torque_limit`` (40 N·m), ``gravity_compensation`` (true), ``feedforward`` (``none``,
``velocity`` or ``inertia``: :class:`~pyclik.sim.mujoco_plant.CascadedServo`) and
``command_period`` (0.01 s, the controller's period, over which the ``velocity`` and
``inertia`` servos ramp to each command). On shutdown it logs each joint's range and peak
torque over every physics step, and how far it passed the range of its references: the
``limit_margin`` the arms file's models need (:mod:`pyclik.ros.arms`).
"""

from __future__ import annotations

import collections
import itertools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pyclik._validation import as_choice, as_non_negative, as_positive, as_vector
from pyclik.errors import InvalidInputError, PyclikError
from pyclik.robot.chain import SerialChain
from pyclik.ros import import_rclpy
from pyclik.ros._node import declare_parameters, open_node, spin
from pyclik.ros.arms import load_arms
from pyclik.sim.plants import FirstOrderServoPlant
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant

NODE_NAME = "pyclik_sim_hw"


PHYSICS = ("servo", "mujoco")
"""Values of the ``physics`` parameter: first-order servo lags, or the MuJoCo twin."""


def physics_defaults() -> dict[str, Any]:
    """The parameters of ``physics:=mujoco`` alone, with their defaults.

    Imported here, not with the module: the servo lags need neither MuJoCo nor numba.
    """
    from pyclik.sim.mujoco_plant import (
        DEFAULT_PHYSICS_RATE_HZ,
        DEFAULT_TORQUE_LIMIT,
        CascadedServo,
    )

    return {
        "physics_rate_hz": DEFAULT_PHYSICS_RATE_HZ,
        "velocity_bandwidth": CascadedServo().velocity_bandwidth,
        "torque_limit": DEFAULT_TORQUE_LIMIT,
        "gravity_compensation": True,
        "feedforward": CascadedServo().feedforward,
        "command_period": 0.01,
    }


class ArmPlants:
    """One :class:`MujocoPlant` per arm, stepped together, as one plant of all the joints.

    Args:
        chains: The arms, in command order.
        servo: The servos of every joint.
        physics_rate_hz: Physics rate [Hz].
    """

    def __init__(
        self, chains: Sequence[SerialChain], servo: CascadedServo, physics_rate_hz: float
    ) -> None:
        from pyclik.sim.mujoco_plant import MujocoPlant

        self.plants: list[MujocoPlant] = [
            MujocoPlant(chain, servo=servo, physics_rate_hz=physics_rate_hz) for chain in chains
        ]
        ends = np.cumsum([0, *(chain.dof for chain in chains)])
        parts = [slice(int(a), int(b)) for a, b in itertools.pairwise(ends)]
        self._arms = list(zip(self.plants, parts, strict=True))

    def __repr__(self) -> str:
        return ", ".join(map(repr, self.plants))

    def reset(self, q0: FloatArray) -> FloatArray:
        """Place every arm at its part of ``q0`` [rad] at rest."""
        return np.concatenate([plant.reset(q0[part]) for plant, part in self._arms])

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Step every arm's physics by ``dt`` [s] under its part of ``reference`` [rad]."""
        return np.concatenate([plant.step(reference[part], dt) for plant, part in self._arms])

    def command(self, reference: FloatArray, period: float) -> None:
        """Give every arm its part of ``reference`` [rad], sent once per ``period`` [s]."""
        for plant, part in self._arms:
            plant.command(reference[part], period)

    def advance(self, dt: float) -> FloatArray:
        """Step every arm's physics by ``dt`` [s] under its last command."""
        return np.concatenate([plant.advance(dt) for plant, _ in self._arms])

    @property
    def velocities(self) -> FloatArray:
        """Joint velocities of all arms [rad/s]."""
        return np.concatenate([p.velocities for p in self.plants])

    @property
    def efforts(self) -> FloatArray:
        """Servo torques of all arms [N·m]."""
        return np.concatenate([p.efforts for p in self.plants])

    def extremes(self, names: Sequence[str]) -> str:
        """Each joint's lowest and highest position [rad] and peak |τ| [N·m] since reset."""
        low, high = (
            np.concatenate(parts)
            for parts in zip(*(p.position_extremes for p in self.plants), strict=True)
        )
        peak = np.concatenate([p.peak_efforts for p in self.plants])
        past = np.concatenate([p.overshoot for p in self.plants])
        return ", ".join(
            f"{name} [{a:.6f}, {b:.6f}] rad peak {t:.3f} N·m past the references {o:.7f} rad"
            for name, a, b, t, o in zip(names, low, high, peak, past, strict=True)
        )


class SimulatedJoints:
    """Joints behind servo loops, with a command delay and measurement noise.

    Args:
        joint_names: The joints, in command order.
        q0: Initial positions [rad], (n,).
        bandwidth: ω_b of each inner loop [rad/s]; unused with ``plant``.
        delay: Time a command takes to reach the inner loop [s].
        noise: Standard deviation of the noise added to each measurement [rad].
        seed: Seed of the noise.
        plant: The joints' plant, default first-order servo lags of ``bandwidth``.
        command_period: The physics' command period [s] (:meth:`ArmPlants.command`).
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        q0: FloatArray,
        bandwidth: float,
        delay: float = 0.0,
        noise: float = 0.0,
        seed: int = 0,
        plant: FirstOrderServoPlant | ArmPlants | None = None,
        command_period: float = 0.01,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        self.plant = plant or FirstOrderServoPlant(bandwidth)
        self.delay = as_non_negative("delay [s]", delay)
        self.noise = as_non_negative("noise [rad]", noise)
        self.command_period = as_non_negative("command_period [s]", command_period)
        self._rng = np.random.default_rng(seed)
        self._q = self.plant.reset(as_vector("initial positions [rad]", q0, len(joint_names)))
        self._reference = self._q.copy()
        self._queue: collections.deque[tuple[float, FloatArray]] = collections.deque()
        self._last: float | None = None

    def command(self, positions: Sequence[float], now: float) -> None:
        """Take a reference for every joint [rad], in order, received at ``now`` [s].

        Raises:
            InvalidInputError: Wrong size or a non-finite value; the command is dropped.
        """
        reference = as_vector("command [rad]", positions, len(self.joint_names))
        self._queue.append((now, reference))

    def command_by_name(self, names: Sequence[str], positions: Sequence[float], now: float) -> None:
        """Take references [rad] for the named joints; the others keep theirs.

        Raises:
            InvalidInputError: An unknown joint, names and positions of different sizes, a
                non-finite value; the command is dropped.
        """
        unknown = [name for name in names if name not in self._index]
        if unknown or len(names) != len(positions):
            raise InvalidInputError(
                f"trajectory command: expected one position per known joint "
                f"({', '.join(self.joint_names)}); got names {list(names)} and "
                f"{len(positions)} positions"
            )
        values = as_vector("trajectory command [rad]", positions, len(names))
        latest = self._queue[-1][1] if self._queue else self._reference
        reference = latest.copy()
        reference[[self._index[name] for name in names]] = values
        self._queue.append((now, reference))

    def step(self, now: float) -> FloatArray:
        """Advance the plant to ``now`` [s]; return the measured positions [rad], (n,).

        Each command takes over at its arrival time plus the delay, also between steps,
        so the plant integrates exactly the references in force over each interval.
        """
        while self._queue and self._queue[0][0] + self.delay <= now:
            received, reference = self._queue.popleft()
            self._advance(received + self.delay)
            self._reference = reference
            if isinstance(self.plant, ArmPlants):
                self.plant.command(reference, self.command_period)
        self._advance(now)
        if self.noise == 0.0:
            return self._q.copy()
        measured: FloatArray = self._q + self._rng.normal(0.0, self.noise, self._q.shape)
        return measured

    def velocities_and_efforts(self) -> tuple[list[float], list[float]]:
        """The physics' joint velocities [rad/s] and torques [N·m]; empty for servo lags."""
        if isinstance(self.plant, ArmPlants):
            return self.plant.velocities.tolist(), self.plant.efforts.tolist()
        return [], []

    def _advance(self, until: float) -> None:
        """Integrate the plant under the current reference up to ``until`` [s]."""
        if self._last is not None and until > self._last:
            self._q = (
                self.plant.advance(until - self._last)
                if isinstance(self.plant, ArmPlants)
                else self.plant.step(self._reference, until - self._last)
            )
        if self._last is None or until > self._last:
            self._last = until


def run_sim_hw(overrides: dict[str, str], ros_args: list[str]) -> int:
    """Run the simulated hardware until interrupted; return the exit status.

    Args:
        overrides: Parameters that beat ``ros_args``, e.g. the command line's ``arms_file``
            (:mod:`pyclik.ros.arms`; default both humanoid arms).
        ros_args: Arguments after ``--ros-args``.

    Raises:
        PyclikError: rclpy is missing, or a parameter or the arms file is wrong.
    """
    import_rclpy()
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    with open_node(NODE_NAME, ros_args, overrides) as node:
        p = declare_parameters(
            node,
            {
                "arms_file": "",
                "rate_hz": 500.0,
                "bandwidth": 30.0,
                "delay": 0.0,
                "noise": 0.0,
                "seed": 0,
                "initial_positions": [],
                "position_controller": "forward_position_controller",
                "trajectory_controller": "joint_trajectory_controller",
                "joint_states_topic": "/joint_states",
                "physics": "servo",
                **physics_defaults(),
            },
        )
        controllers = load_arms(Path(p["arms_file"]) if p["arms_file"] else None)
        names = [name for c in controllers.values() for name in c.chain.joint_names]
        plant = physics_plant(p, [c.chain for c in controllers.values()])
        joints = SimulatedJoints(
            names,
            np.asarray(p["initial_positions"] or [0.0] * len(names), dtype=np.float64),
            float(p["bandwidth"]),
            float(p["delay"]),
            float(p["noise"]),
            int(p["seed"]),
            plant,
            float(p["command_period"]),
        )
        rate_hz = as_positive("parameter rate_hz [Hz]", float(p["rate_hz"]))
        logger = node.get_logger()
        publisher = node.create_publisher(JointState, p["joint_states_topic"], 10)

        def on_command(message: Any) -> None:
            try:
                joints.command(message.data, time.monotonic())
            except PyclikError as exc:
                logger.error(f"command dropped: {exc}", throttle_duration_sec=1.0)

        def on_trajectory(message: Any) -> None:
            if not message.points:
                logger.error("trajectory command dropped: no points", throttle_duration_sec=1.0)
                return
            try:
                joints.command_by_name(
                    list(message.joint_names), message.points[-1].positions, time.monotonic()
                )
            except PyclikError as exc:
                logger.error(f"command dropped: {exc}", throttle_duration_sec=1.0)

        def on_timer() -> None:
            measured = joints.step(time.monotonic())
            message = JointState()
            message.header.stamp = node.get_clock().now().to_msg()
            message.name = names
            message.position = measured.tolist()
            message.velocity, message.effort = joints.velocities_and_efforts()
            publisher.publish(message)

        node.create_subscription(
            Float64MultiArray, f"/{p['position_controller']}/commands", on_command, 10
        )
        node.create_subscription(
            JointTrajectory, f"/{p['trajectory_controller']}/joint_trajectory", on_trajectory, 10
        )
        node.create_timer(1.0 / rate_hz, on_timer)
        logger.info(
            f"ready: {len(names)} joints ({', '.join(names)}), servo bandwidth "
            f"{float(p['bandwidth']):g} rad/s, delay {joints.delay:g} s, noise "
            f"{joints.noise:g} rad; {p['joint_states_topic']} at {rate_hz:g} Hz"
            + (f"; physics: {joints.plant!r}" if plant is not None else "")
        )
        spin(node)
        if plant is not None:
            logger.info(f"physics over every step: {plant.extremes(names)}")
    return 0


def physics_plant(parameters: dict[str, Any], chains: Sequence[SerialChain]) -> ArmPlants | None:
    """The MuJoCo arms of ``physics:=mujoco``; None (servo lags) for ``physics:=servo``.

    Raises:
        InvalidInputError: An unknown ``physics``, or a physics parameter without mujoco.
    """
    physics = as_choice("parameter physics", parameters["physics"], PHYSICS)
    if physics == "servo":
        given = [k for k, v in physics_defaults().items() if parameters[k] != v]
        if given:
            raise InvalidInputError(
                f"parameter {given[0]}: has no effect without physics:=mujoco (--physics mujoco)"
            )
        return None
    from pyclik.sim.mujoco_plant import CascadedServo

    if not isinstance(parameters["gravity_compensation"], bool):
        raise InvalidInputError(
            "parameter gravity_compensation: expected true or false, got "
            f"{parameters['gravity_compensation']!r}"
        )
    servo = CascadedServo(
        bandwidth=float(parameters["bandwidth"]),
        velocity_bandwidth=float(parameters["velocity_bandwidth"]),
        torque_limit=float(parameters["torque_limit"]),
        gravity_compensation=parameters["gravity_compensation"],
        feedforward=str(parameters["feedforward"]),
    )
    return ArmPlants(chains, servo, float(parameters["physics_rate_hz"]))
