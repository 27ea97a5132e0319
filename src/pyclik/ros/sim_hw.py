"""Simulated hardware: ``pyclik ros sim-hw``, the arms' inner position loops over ROS 2.

Stands in for a ros2_control robot: it takes the references the controller node sends and
moves each joint as a :class:`~pyclik.sim.plants.FirstOrderServoPlant` (the cascaded inner
loop of Section VI), optionally after a command delay and with Gaussian measurement noise,
and publishes ``sensor_msgs/JointState`` on ``/joint_states``.

It subscribes to both command forms: ``std_msgs/Float64MultiArray`` on
``/<position_controller>/commands`` (every joint, in the order of the arms file or of the
stack file's tree) and ``trajectory_msgs/JointTrajectory`` on
``/<trajectory_controller>/joint_trajectory``, whose last point is taken as the reference by
joint name at once (the plant's lag stands in for the interpolation). A command of the wrong
size, with unknown joints or non-finite values is ignored and logged.

With ``physics:=mujoco`` (``pyclik ros sim-hw --physics mujoco``) the joints are the MuJoCo
twin of their tree (:func:`pyclik.sim.mujoco_tree.tree_physics_plant`): the stack file's
tree, or the arms as the branches of one base (:func:`commanded_tree`), one model whose
physics step advances them all, each arm moving as it would alone. Rigid-body dynamics at
``physics_rate_hz`` (1 kHz), each joint behind a cascaded position servo of position-loop
``bandwidth``, and ``/joint_states`` carries the joint velocities and the servo torques
(efforts) as well. The physics runs in a thread of its own, one step per period of the wall
clock (:class:`RealTimePhysics`, ``SCHED_FIFO`` at ``physics_priority`` where permitted),
which publishes ``/joint_states`` at ``rate_hz``: the physics rate is the servos', the state
rate only needs to be a few times the controller's 100 Hz. The servo lags, exact over any
interval, are stepped by the same thread once per state period. When the node stops it logs
the physics timing (real-time factor, late periods) and, with MuJoCo, each joint's extremes
and peak torque. The masses and inertias are the tree's own inertials, or without any (the
humanoid's arms) the assumed ones of :func:`~pyclik.sim.mujoco_plant.default_link_inertias`.

With ``stack_file`` (``--stack``, :mod:`pyclik.ros.stack_file`) in place of ``arms_file``
the joints are a kinematic tree's, every one of them in the tree's order: one
``/joint_states`` over all of them, one command vector over all.

Parameters (``-p NAME:=VALUE``): ``arms_file``, ``stack_file``, ``rate_hz`` (500),
``bandwidth`` (30 rad/s), ``delay`` (0 s), ``noise`` (0 rad, standard deviation), ``seed``
(0), ``initial_positions`` (all zeros; a stack file's tree: zeros moved inside the limits
it plans within, its ``limit_margin``), ``position_controller``, ``trajectory_controller``,
``joint_states_topic``, ``physics`` (``servo`` or ``mujoco``), ``physics_priority`` (50; 0
for ordinary scheduling; the executor, which takes the commands, one below); with
``physics:=mujoco`` only: ``physics_rate_hz`` (1000 Hz), ``velocity_bandwidth`` (200
rad/s), ``torque_limit`` (40 N·m), ``gravity_compensation`` (true), ``feedforward``
(``none``, ``velocity`` or ``inertia``: :class:`~pyclik.sim.mujoco_plant.CascadedServo`)
and ``command_period`` (0.01 s, the controller's period, over which the ``velocity`` and
``inertia`` servos ramp to each command). On shutdown it logs each joint's range and peak
torque over every physics step, and how far it passed the range of its references: the
``limit_margin`` the arms file's models need (:mod:`pyclik.ros.arms`).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pyclik._validation import as_non_negative, as_positive, as_vector
from pyclik.errors import ConfigError, InvalidInputError, PyclikError
from pyclik.robot.tree import KinematicTree
from pyclik.ros import import_rclpy
from pyclik.ros._node import (
    REALTIME_PRIORITY,
    ask_for_realtime,
    check_priority,
    declare_parameters,
    open_node,
    spin,
)
from pyclik.ros.arms import load_arms
from pyclik.ros.stack_file import load_stack_file
from pyclik.sim.plants import FirstOrderServoPlant
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.sim.mujoco_plant import MujocoPlant

NODE_NAME = "pyclik_sim_hw"


WATCH_PERIOD = 0.05
"""How often the node checks the physics thread [s] (and so how soon it sees a signal)."""


def physics_extremes(plant: MujocoPlant, names: Sequence[str]) -> str:
    """Each joint's range [rad], peak |τ| [N·m] and overshoot past its references [rad]."""
    low, high = plant.position_extremes
    return ", ".join(
        f"{name} [{a:.6f}, {b:.6f}] rad peak {t:.3f} N·m past the references {o:.7f} rad"
        for name, a, b, t, o in zip(
            names, low, high, plant.peak_efforts, plant.overshoot, strict=True
        )
    )


class SimulatedJoints:
    """Joints behind servo loops, with a command delay and measurement noise.

    Thread-safe: commands may come from one thread while another advances the plant.

    Args:
        joint_names: The joints, in command order.
        q0: Initial positions [rad], (n,).
        bandwidth: ω_b of each inner loop [rad/s]; unused with ``plant``.
        delay: Time a command takes to reach the inner loop [s].
        noise: Standard deviation of the noise added to each measurement [rad].
        seed: Seed of the noise.
        plant: The joints' plant, default first-order servo lags of ``bandwidth``.
        command_period: The physics' command period [s] (``MujocoPlant.command``).
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        q0: FloatArray,
        bandwidth: float,
        delay: float = 0.0,
        noise: float = 0.0,
        seed: int = 0,
        plant: FirstOrderServoPlant | MujocoPlant | None = None,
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
        self._lock = threading.Lock()

    def command(self, positions: Sequence[float], now: float) -> None:
        """Take a reference for every joint [rad], in order, received at ``now`` [s].

        Raises:
            InvalidInputError: Wrong size or a non-finite value; the command is dropped.
        """
        reference = as_vector("command [rad]", positions, len(self.joint_names))
        with self._lock:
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
        with self._lock:
            latest = self._queue[-1][1] if self._queue else self._reference
            reference = latest.copy()
            reference[[self._index[name] for name in names]] = values
            self._queue.append((now, reference))

    def step(self, now: float) -> FloatArray:
        """Advance the plant to ``now`` [s]; return the measured positions [rad], (n,)."""
        self.advance(now)
        return self.measure()

    def advance(self, now: float) -> None:
        """Advance the plant to ``now`` [s].

        Each command takes over at its arrival time plus the delay, also between steps,
        so the plant integrates exactly the references in force over each interval.
        """
        with self._lock:
            while self._queue and self._queue[0][0] + self.delay <= now:
                received, reference = self._queue.popleft()
                self._advance(received + self.delay)
                self._reference = reference
                self.plant.command(reference, self.command_period)
            self._advance(now)

    def measure(self) -> FloatArray:
        """The measured positions [rad], (n,): the plant's, plus the noise."""
        with self._lock:
            q = self._q.copy()
        if self.noise == 0.0:
            return q
        measured: FloatArray = q + self._rng.normal(0.0, self.noise, q.shape)
        return measured

    def velocities_and_efforts(self) -> tuple[list[float], list[float]]:
        """The physics' joint velocities [rad/s] and torques [N·m]; empty for servo lags."""
        if isinstance(self.plant, FirstOrderServoPlant):
            return [], []
        with self._lock:
            return self.plant.velocities.tolist(), self.plant.efforts.tolist()

    def _advance(self, until: float) -> None:
        """Integrate the plant under the current reference up to ``until`` [s]."""
        if self._last is not None and until > self._last:
            self._q = self.plant.advance(until - self._last)
        if self._last is None or until > self._last:
            self._last = until


class RealTimePhysics:
    """Advances the joints by one physics period per period of the wall clock, in a thread.

    Real hardware's servos run every period whatever the ROS side does; so does this loop,
    beside the node's executor (MuJoCo and the servo kernel release the GIL while they
    compute). A period whose step comes only in a later period (the thread was not
    scheduled in time) is *late*: its step is taken then, so the simulated time keeps up
    with the wall clock as long as the machine can keep up at all.

    The thread also publishes the state, every ``state_period`` after the step that ends
    it: a timer of the node's executor would hold the GIL for each of its callbacks
    (rclpy's executor is Python) and delay the physics periods that fall in them.

    Like ros2_control's controller manager, the thread asks for real-time scheduling
    (``SCHED_FIFO`` at ``priority``), so that other processes on a busy machine do not
    delay its periods; where that is not permitted it runs under ordinary scheduling, and
    :meth:`start` says so. Under ordinary scheduling a loaded machine makes a large share of
    the periods late (docs/design/measured-choices.md).

    Args:
        joints: The joints to advance.
        period: Physics period [s].
        publish: Called with the time [s] after the steps that end each state period.
        state_period: Period of ``publish`` [s], at least ``period``.
        priority: ``SCHED_FIFO`` priority of the thread, 1 to 99; 0 for ordinary scheduling.

    If the plant or ``publish`` fails, the thread ends and :meth:`check` raises the error.
    """

    def __init__(
        self,
        joints: SimulatedJoints,
        period: float,
        publish: Callable[[], None],
        state_period: float,
        priority: int = 0,
    ) -> None:
        self.joints = joints
        self.period = as_positive("physics period [s]", period)
        self.state_period = max(self.period, as_positive("state period [s]", state_period))
        self.priority = check_priority("physics_priority", priority)
        self.scheduling = ""
        self.steps = 0
        self.late = 0
        self.largest_lag = 0.0
        self.wall_time = 0.0
        self.error: Exception | None = None
        self._publish = publish
        self._scheduled = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="physics", daemon=True)

    def start(self) -> str:
        """Start stepping from now; return the thread's scheduling, in words."""
        self._thread.start()
        self._scheduled.wait()
        return self.scheduling

    def stop(self) -> None:
        """Stop stepping and wait for the thread."""
        self._stop.set()
        self._thread.join()

    def check(self) -> None:
        """Raise the error that stopped the physics, if one did."""
        if self.error is not None:
            raise self.error

    def report(self) -> str:
        """Steps, real-time factor, late periods and the largest lag, as one line."""
        simulated = self.steps * self.period
        factor = simulated / self.wall_time if self.wall_time > 0.0 else math.nan
        share = self.late / self.steps if self.steps else 0.0
        return (
            f"physics timing: {self.steps} steps of {self.period * 1e3:g} ms, "
            f"{simulated:.3f} s simulated in {self.wall_time:.3f} s (real-time factor "
            f"{factor:.4f}); {self.late} late ({share * 100:.3f} %), largest lag "
            f"{self.largest_lag * 1e3:.2f} ms"
        )

    def _run(self) -> None:
        self.scheduling = ask_for_realtime(self.priority)
        self._scheduled.set()
        start = time.monotonic()
        published = -math.inf
        try:
            self.joints.advance(start)
            while not self._stop.is_set():
                wait = start + (self.steps + 1) * self.period - time.monotonic()
                if wait > 0.0:
                    time.sleep(wait)
                due = int((time.monotonic() - start) / self.period)
                if due <= self.steps:
                    continue
                simulated = start + due * self.period
                self.joints.advance(simulated)
                self.late += due - self.steps - 1
                self.steps = due
                self.wall_time = time.monotonic() - start
                self.largest_lag = max(self.largest_lag, self.wall_time - due * self.period)
                if simulated - published >= self.state_period - 0.5 * self.period:
                    published = simulated
                    self._publish()
        # The thread's boundary: whatever failed is raised again in the node (check).
        except Exception as exc:
            self.error = exc


def run_sim_hw(overrides: dict[str, str], ros_args: list[str]) -> int:
    """Run the simulated hardware until interrupted; return the exit status.

    Args:
        overrides: Parameters that beat ``ros_args``, e.g. the command line's ``arms_file``
            (:mod:`pyclik.ros.arms`; default both humanoid arms) or ``stack_file`` (one
            tree, :mod:`pyclik.ros.stack_file`).
        ros_args: Arguments after ``--ros-args``.

    Raises:
        PyclikError: rclpy is missing, or a parameter, the arms file or the stack file is
            wrong, or both files are given.
    """
    import_rclpy()
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    # Imported here, not with the module: MuJoCo's plant pulls in numba, which the servo
    # lags and the module's importers (the command line's parser) need not.
    from pyclik.sim.mujoco_tree import physics_parameters, tree_physics_plant

    with open_node(NODE_NAME, ros_args, overrides) as node:
        p = declare_parameters(
            node,
            {
                "arms_file": "",
                "stack_file": "",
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
                "physics_priority": REALTIME_PRIORITY,
                **physics_parameters(),
            },
        )
        tree = commanded_tree(p["arms_file"], p["stack_file"])
        names = list(tree.joint_names)
        plant = tree_physics_plant(p, tree)
        joints = SimulatedJoints(
            names,
            np.asarray(
                p["initial_positions"] or default_start(tree, bool(p["stack_file"])),
                dtype=np.float64,
            ),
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

        def publish() -> None:
            measured = joints.measure()
            message = JointState()
            message.header.stamp = node.get_clock().now().to_msg()
            message.name = names
            message.position = measured.tolist()
            message.velocity, message.effort = joints.velocities_and_efforts()
            publisher.publish(message)

        state_period = 1.0 / rate_hz
        # A thread, not an executor timer: rclpy's executor, in Python, would cost about a
        # quarter of a core to wake at 500 Hz, CPU a browser drawing the view beside it needs.
        physics = RealTimePhysics(
            joints,
            state_period if plant is None else plant.timestep,
            publish,
            state_period,
            int(p["physics_priority"]),
        )
        # Wakes the executor, so that it sees a signal (and a failed physics) soon.
        node.create_timer(WATCH_PERIOD, physics.check)
        node.create_subscription(
            Float64MultiArray, f"/{p['position_controller']}/commands", on_command, 10
        )
        node.create_subscription(
            JointTrajectory, f"/{p['trajectory_controller']}/joint_trajectory", on_trajectory, 10
        )
        logger.info(
            f"ready: {len(names)} joints ({', '.join(names)}), servo bandwidth "
            f"{float(p['bandwidth']):g} rad/s, delay {joints.delay:g} s, noise "
            f"{joints.noise:g} rad; {p['joint_states_topic']} at {rate_hz:g} Hz"
            + (f"; physics: {joints.plant!r}" if plant is not None else "")
        )
        scheduling = physics.start()
        # This thread, the executor's, holds the GIL the physics thread needs: under ordinary
        # scheduling a busy process preempts it while it does, and the physics periods come
        # late (docs/design/measured-choices.md). It also stamps each command as it takes it
        # (SimulatedJoints.command), and commands taken in bunches reach the servos as steps.
        # Real hardware reads each command in its real-time loop: this one runs just below it.
        taking = ask_for_realtime(max(0, physics.priority - 1))
        (logger.info if "refused" not in scheduling + taking else logger.warning)(
            f"physics thread: {scheduling}; commands taken at {taking}"
        )
        try:
            spin(node)
        finally:
            physics.stop()
            logger.info(physics.report())
        if plant is not None:
            logger.info(f"physics over every step: {physics_extremes(plant, names)}")
    return 0


def default_start(tree: KinematicTree, from_stack_file: bool) -> FloatArray:
    """The joints' start without ``initial_positions`` [rad or m]: zeros.

    A stack file's tree moves them inside the limits it plans within (its ``limit_margin``),
    as a tree simulation file's default q0 is: a start on the robot's own limit is one its
    servos pass as the motion sets off.
    """
    start = np.zeros(tree.joint_count)
    return np.clip(start, tree.lower, tree.upper) if from_stack_file else start


def commanded_tree(arms_file: str, stack_file: str) -> KinematicTree:
    """The commanded joints as one tree: the stack file's, or the arms file's arms.

    The arms (default both humanoid arms) are the branches of one fixed base
    (:meth:`KinematicTree.from_chains`), in the order of the arms file, each arm's tool a
    frame named after its chain: so their twin is one model whose step advances them all,
    each arm moving as it would alone (the inertia is block diagonal).

    Raises:
        InvalidInputError: Both files are given.
        ConfigError: The file is wrong, or two of its arms share a joint or chain name.
    """
    if stack_file:
        if arms_file:
            raise InvalidInputError(
                "parameter stack_file: gives the joints of one tree; expected it or "
                "arms_file (--arms), not both"
            )
        return load_stack_file(Path(stack_file)).tree
    chains = [c.chain for c in load_arms(Path(arms_file) if arms_file else None).values()]
    try:
        return KinematicTree.from_chains(chains, name=" + ".join(chain.name for chain in chains))
    except InvalidInputError as exc:
        raise ConfigError(f"{arms_file}: arms: {exc}; each arm needs joints of its own") from None
