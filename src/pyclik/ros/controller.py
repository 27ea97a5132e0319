"""The controller node: ``pyclik ros controller`` (Section VI's outer loop over ROS 2).

Topics (``~`` is the node name, ``pyclik_controller``):

- subscribes ``/joint_states`` (``sensor_msgs/JointState``, best effort, so that reliable
  and best-effort publishers both connect), mapped by joint name;
- publishes the joint references every cycle, once a valid joint state has arrived, as
  ``std_msgs/Float64MultiArray`` on ``/<position_controller>/commands`` (a ros2_control
  forward position controller; the joints arm by arm in the order of the arms file, or
  a stack file's tree's in the tree's order) or,
  with ``command_interface:=trajectory``, as a one-point ``trajectory_msgs/JointTrajectory``
  reached in one period on ``/<trajectory_controller>/joint_trajectory``;
- publishes per arm of an arms file (its tool), or per frame task of a stack file's tree
  (its frame), ``~/<name>/actual_pose`` and, while a motion runs, ``~/<name>/desired_pose``
  (``geometry_msgs/PoseStamped`` in ``frame_id``) and ``~/<name>/tracking_error``
  (``std_msgs/Float64MultiArray``: ``p_d − p`` [m], then ``log(R_d Rᵀ)`` [rad]; a frame
  task's: the rows it takes, the error its step solved for);
- subscribes ``~/start_motion`` (``std_msgs/String``: the path of a motion file), refused
  while a motion runs, for that reason first;
- publishes ``~/status`` (``std_msgs/String``, transient local: late subscribers get the
  recent lines): started, finished (with errors and loop timing), refused, aborted, holding.

The joints are an arms file's (:mod:`pyclik.ros.arms`, one step per arm:
:class:`~pyclik.ros.loop.OuterLoop`) or, with ``stack_file``, one tree's
(:mod:`pyclik.ros.stack_file`, every task on every joint in one step:
:class:`~pyclik.ros.tree_loop.TreeLoop`).

Parameters (``-p NAME:=VALUE`` on the command line, or ``--params-file``): ``arms_file``,
``stack_file``, ``motion``, ``log_dir``, ``rate_hz`` (100), ``stale_timeout`` (0.2 s),
``start_position_tolerance`` (0.01 m), ``start_angle_tolerance`` (0.05 rad),
``feedback_margin`` (0.05 rad), ``command_interface`` (``position`` or ``trajectory``),
``position_controller`` (``forward_position_controller``), ``trajectory_controller``
(``joint_trajectory_controller``), ``frame_id`` (``base``), ``joint_states_topic``,
``loop_priority`` (50; 0 for ordinary scheduling).

Threads: one executor thread runs the control timer and the subscriptions and alone
touches the :class:`~pyclik.ros.loop.OuterLoop`; a worker thread prepares motions and
writes the reports of ended ones, and the timer takes its results between cycles. The
joint states are taken by the timer at the start of each cycle, with their reception
times, from a subscription of a second node that no executor spins
(``pyclik_controller_feedback``): woken for each of them (500 per second from the simulated
hardware), rclpy's executor rebuilt its wait set in Python each time, about half the
node's CPU time. The
compiled steps are compiled (or loaded from numba's cache) before the node says ``ready``
and subscribes, so no cycle waits for numba. Like ros2_control's controller manager, the
executor thread asks for real-time scheduling (``SCHED_FIFO`` at ``loop_priority``), so
that other programs on the machine (a browser drawing the view in software, a build) do
not stretch the loop's periods; the threads and processes it starts later do not inherit
it. Where it is refused the loop runs under ordinary scheduling, and ``ready`` says so.
"""

from __future__ import annotations

import collections
import math
import re
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from pyclik.control.controller import ClikController
from pyclik.errors import InvalidInputError, PyclikError
from pyclik.paper import motion_path_defaults
from pyclik.robot.kinematics import Pose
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
from pyclik.ros.loop import CycleOutput, EndedMotion, FeedbackLoop, LoopSettings, OuterLoop
from pyclik.ros.stack_file import load_stack_file
from pyclik.ros.tree_loop import TreeLoop
from pyclik.trajectory.motion import Motion, PathDefaults, load_motion
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.view.browser import LiveView, Model

NODE_NAME = "pyclik_controller"
COMMAND_INTERFACES = ("position", "trajectory")
_T = TypeVar("_T")
_REPEAT_PERIOD = 1.0
"""The same feedback complaint is reported at most once per this many seconds [s]."""

TOPIC_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""What an arm's or a frame task's name must be to name its topics (a ROS name token)."""

PATH_DEFAULTS = motion_path_defaults()
"""Motion files' ellipse defaults for the humanoid's arms: the paper's."""


def path_defaults(arms: dict[str, ClikController]) -> dict[str, PathDefaults]:
    """:data:`PATH_DEFAULTS` of the arms that are the humanoid's (built from its DH table).

    A URDF arm named ``right`` or ``left`` gets none: the paper's ellipse is not near its
    tool, so a motion file's ellipse must give its centre there.
    """
    return {
        arm: defaults
        for arm, defaults in PATH_DEFAULTS.items()
        if arm in arms and arms[arm].chain.dh_rows is not None
    }


def quaternion_xyzw(rotation: FloatArray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix, ``w ≥ 0``.

    Shepperd's method (J. Guidance and Control 1(3), 1978): take the square root of the
    largest of the four diagonal combinations, so no division is by a small number.
    """
    r = rotation
    trace = float(np.trace(r))
    largest = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if largest == 0:
        s = 2.0 * math.sqrt(1.0 + trace)  # 4w
        q = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], 0.25 * s * s]) / s
    else:
        i = largest - 1
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])  # 4 q_i
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    if q[3] < 0.0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def _settings(node: Any) -> tuple[LoopSettings, dict[str, str], int]:
    """Declare the node's parameters and read them once; the last is ``loop_priority``."""
    defaults = LoopSettings()
    numbers = {
        "rate_hz": defaults.rate_hz,
        "stale_timeout": defaults.stale_timeout,
        "start_position_tolerance": defaults.start_position_tolerance,
        "start_angle_tolerance": defaults.start_angle_tolerance,
        "feedback_margin": defaults.feedback_margin,
    }
    texts = {
        "arms_file": "",
        "stack_file": "",
        "motion": "",
        "log_dir": "",
        "command_interface": "position",
        "position_controller": "forward_position_controller",
        "trajectory_controller": "joint_trajectory_controller",
        "frame_id": "base",
        "joint_states_topic": "/joint_states",
    }
    values = declare_parameters(node, {**numbers, **texts, "loop_priority": REALTIME_PRIORITY})
    if values["command_interface"] not in COMMAND_INTERFACES:
        raise InvalidInputError(
            f"parameter command_interface: expected one of {', '.join(COMMAND_INTERFACES)}; "
            f"got {values['command_interface']!r}"
        )
    settings = LoopSettings(
        **{name: float(values[name]) for name in numbers},
        log_dir=Path(values["log_dir"]) if values["log_dir"] else None,
    )
    priority = check_priority("loop_priority", int(values["loop_priority"]))
    return settings, {name: str(values[name]) for name in texts}, priority


class _Outputs:
    """What the node publishes: commands, tool poses, tracking errors and status lines.

    Args:
        node: The rclpy node.
        loop: The outer loop, for the joint names.
        frames: The arms (or a tree's frame tasks) whose poses and errors are published.
        texts: The node's text parameters (controllers, frame).
        period: Control period [s]; a trajectory command is to be reached in one period.

    Raises:
        InvalidInputError: A name that cannot be part of a topic's name.
    """

    def __init__(
        self,
        node: Any,
        loop: FeedbackLoop[Any, Any],
        frames: tuple[str, ...],
        texts: dict[str, str],
        period: float,
    ) -> None:
        from geometry_msgs.msg import PoseStamped
        from rclpy.duration import Duration
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import Float64MultiArray, String
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        self._node = node
        self._loop = loop
        self._frame_id = texts["frame_id"]
        self._pose_type, self._array_type, self._string_type = (
            PoseStamped,
            Float64MultiArray,
            String,
        )
        self._trajectory_types = (JointTrajectory, JointTrajectoryPoint)
        self._one_period = Duration(seconds=period).to_msg()
        self.trajectory_mode = texts["command_interface"] == "trajectory"
        if self.trajectory_mode:
            self.command_topic = f"/{texts['trajectory_controller']}/joint_trajectory"
            self._commands = node.create_publisher(JointTrajectory, self.command_topic, 10)
        else:
            self.command_topic = f"/{texts['position_controller']}/commands"
            self._commands = node.create_publisher(Float64MultiArray, self.command_topic, 10)
        source = texts["stack_file"] or texts["arms_file"]
        for name in frames:
            if not TOPIC_TOKEN.fullmatch(name):
                raise InvalidInputError(
                    f"{source}: {name!r}: names the topics ~/{name}/actual_pose, … of its "
                    "frame; expected letters, digits and _, not starting with a digit"
                )
        self._poses = {
            (name, kind): node.create_publisher(PoseStamped, f"~/{name}/{kind}_pose", 10)
            for name in frames
            for kind in ("actual", "desired")
        }
        self._errors = {
            name: node.create_publisher(Float64MultiArray, f"~/{name}/tracking_error", 10)
            for name in frames
        }
        history = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy leaves it unannotated
            depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self._status = node.create_publisher(String, "~/status", history)
        self._said: dict[str, float] = {}

    def status(self, text: str, level: str = "info", *, repeat_key: str | None = None) -> None:
        """Log ``text`` and publish it on ``~/status``; once a second per ``repeat_key``."""
        if repeat_key is not None:
            now = time.monotonic()
            key = f"{repeat_key}:{text}"
            if now - self._said.get(key, -np.inf) < _REPEAT_PERIOD:
                return
            self._said[key] = now
        # One call site per severity: rclpy refuses two severities from one line of code.
        logger = self._node.get_logger()
        if level == "error":
            logger.error(text)
        elif level == "warn":
            logger.warning(text)
        else:
            logger.info(text)
        self._status.publish(self._string_type(data=text))

    def cycle(self, output: CycleOutput) -> None:
        """Publish one cycle: its status lines, the command, the poses and errors."""
        for line in output.events:
            self.status(line)
        for line in output.warnings:
            self.status(line, "warn")
        if output.reference is None:
            return
        references = output.reference.tolist()
        if self.trajectory_mode:
            trajectory_type, point_type = self._trajectory_types
            point = point_type(positions=references, time_from_start=self._one_period)
            command = trajectory_type(joint_names=list(self._loop.joint_names), points=[point])
        else:
            command = self._array_type(data=references)
        self._commands.publish(command)
        for name, part in output.frames.items():
            self._poses[name, "actual"].publish(self._pose(part.actual))
            if part.desired is not None and part.error is not None:
                self._poses[name, "desired"].publish(self._pose(part.desired))
                self._errors[name].publish(self._array_type(data=part.error.tolist()))

    def _pose(self, pose: Pose) -> Any:
        message = self._pose_type()
        message.header.stamp = self._node.get_clock().now().to_msg()
        message.header.frame_id = self._frame_id
        message.pose.position.x, message.pose.position.y, message.pose.position.z = (
            float(v) for v in pose.position
        )
        orientation = message.pose.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = quaternion_xyzw(pose.rotation)
        return message


class _Jobs:
    """Work done beside the control cycle, one job at a time, in order of submission.

    Preparing a motion and reporting an ended one take from milliseconds to a second; in
    the executor's thread they would delay the control timer and leave joint states
    queued. A worker thread runs them instead; the control cycle takes the results, so
    the loop's state is only ever touched by the executor's thread.
    """

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pyclik-worker")
        self._jobs: collections.deque[
            tuple[Future[Any], Callable[[Any], None], Callable[[PyclikError], None]]
        ] = collections.deque()

    def submit(
        self,
        work: Callable[[], _T],
        done: Callable[[_T], None],
        failed: Callable[[PyclikError], None],
    ) -> None:
        """Run ``work`` on the worker; :meth:`deliver` passes its result to ``done``."""
        self._jobs.append((self._pool.submit(work), done, failed))

    def deliver(self) -> None:
        """Hand the results of the finished jobs, in order, to their callbacks."""
        while self._jobs and self._jobs[0][0].done():
            future, done, failed = self._jobs.popleft()
            try:
                result = future.result()
            except PyclikError as exc:
                failed(exc)
            else:
                done(result)

    def close(self) -> None:
        """Let the submitted jobs finish (a report writes its logs), then end the worker."""
        self._pool.shutdown(wait=True)


def _take_waiting(subscription: Any) -> Iterator[tuple[Any, dict[str, int]]]:
    """The messages waiting in ``subscription``'s queue, with their infos, oldest first.

    rclpy's executors run a ready timer before the ready subscriptions and take one
    message per subscription per wait, so the control timer would decide on stale
    feedback while fresh joint states wait behind it. This takes them as the executor
    itself does.
    """
    while True:
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if taken is None:
            return
        yield taken


def _received(info: dict[str, int], now: float) -> float:
    """When the middleware received a message [s], on ``time.monotonic``'s clock.

    The message info stamps the reception on the system clock [ns]; where the middleware
    leaves it out (0), the message counts as received ``now``.
    """
    stamp = info.get("received_timestamp", 0)
    if not stamp:
        return now
    return now - max(0.0, (time.time_ns() - stamp) * 1e-9)


def _view_samples(
    loop: OuterLoop | TreeLoop, measured: FloatArray, output: CycleOutput
) -> dict[str, Any]:
    """The view's sample of a cycle: per arm or the tree, its measured joints and targets.

    An arm's desired tool pose, or the tree's frame and relative tasks' targets; None for
    none while idle.
    """
    if isinstance(loop, TreeLoop):
        return {loop.tree.name: (measured, loop.desired_poses(output))}
    samples = {}
    for arm, part in loop.slices.items():
        desired = output.frames[arm].desired if arm in output.frames else None
        position, rotation = (
            (None, None) if desired is None else (desired.position, desired.rotation)
        )
        samples[arm] = (measured[part].copy(), position, rotation)
    return samples


def _view_models(loop: OuterLoop | TreeLoop) -> dict[str, Model]:
    """What the view draws: each arm's chain, or the tree with its frame tasks (and meshes).

    Raises:
        UrdfError: The stack file's URDF cannot be read for its meshes.
    """
    if isinstance(loop, TreeLoop):
        from pyclik.view.tree_run import tree_model

        return {loop.tree.name: tree_model(loop.stack, loop.stack_file.urdf)}
    return {arm: c.chain for arm, c in loop.controllers.items()}


def _loop(
    texts: dict[str, str], settings: LoopSettings
) -> tuple[OuterLoop | TreeLoop, Callable[[Path], Motion]]:
    """The outer loop of the arms file or of the stack file, and how it reads motion files.

    Raises:
        InvalidInputError: Both files are given.
        ConfigError: The file is wrong.
    """
    if texts["stack_file"]:
        if texts["arms_file"]:
            raise InvalidInputError(
                "parameter stack_file: drives one tree, whose joints are the commanded ones; "
                "expected it or arms_file (--arms), not both"
            )
        stack_file = load_stack_file(Path(texts["stack_file"]))
        tasks = stack_file.motion_tasks
        return TreeLoop(stack_file, settings), lambda path: load_motion(path, tasks=tasks)
    arms = load_arms(Path(texts["arms_file"]) if texts["arms_file"] else None)
    defaults = path_defaults(arms)
    return OuterLoop(arms, settings), lambda path: load_motion(path, defaults=defaults)


def run_controller(
    overrides: dict[str, str],
    ros_args: list[str],
    view: dict[str, Any] | None = None,
    *,
    exit_after: bool = False,
) -> int:
    """Run the controller node until it is interrupted; return the exit status.

    Args:
        overrides: Parameters that beat ``ros_args``: the command line's ``arms_file``
            (:mod:`pyclik.ros.arms`; default both humanoid arms) or ``stack_file`` (one
            tree, :mod:`pyclik.ros.stack_file`), ``motion`` (run once the first valid
            joint state has arrived) and ``log_dir``.
        ros_args: Arguments after ``--ros-args`` (``-p name:=value``, ``--params-file``).
        view: Keyword arguments of :class:`pyclik.view.browser.LiveView` (``host``,
            ``port``) to show the arms or the tree live in the browser, or None. Each cycle
            hands the view its measurement and desired poses (a tree's: of its frame and
            relative tasks) and returns: the view draws in a process of its own.
        exit_after: End the node once the ``motion`` has ended and its report is written:
            status 0 if it finished (a tree's: and tracked), 1 if it was aborted, refused
            or (a tree's) not tracked (said on stderr).

    Returns:
        0, or with ``exit_after`` the motion's status; 0 when interrupted.

    Raises:
        PyclikError: rclpy is missing, a parameter, the arms or stack file or the motion
            file is wrong, both an arms and a stack file are given, an arm or frame task's
            name cannot name its topics, or ``exit_after`` has no ``motion``; nothing is
            published.
    """
    import_rclpy()
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    loop: OuterLoop | TreeLoop | None = None
    browser: LiveView | None = None
    feedback: Any = None
    jobs = _Jobs()
    # With exit_after: the motion's end, as the line saying it and the exit status.
    ending: tuple[str, int] | None = None
    with open_node(NODE_NAME, ros_args, overrides) as node:
        try:
            settings, texts, priority = _settings(node)
            loop, read_motion = _loop(texts, settings)
            if exit_after and not texts["motion"]:
                raise InvalidInputError("--exit-after: has no effect without a motion (--motion)")
            pending: Motion | None = read_motion(Path(texts["motion"])) if texts["motion"] else None
            frames = (
                tuple(loop.controllers) if isinstance(loop, OuterLoop) else loop.frame_task_names
            )
            outputs = _Outputs(node, loop, frames, texts, 1.0 / settings.rate_hz)

            def refuse(exc: PyclikError) -> None:
                outputs.status(f"motion refused: {exc}", "error")

            def refuse_and_end(exc: PyclikError) -> None:
                nonlocal ending
                refuse(exc)
                ending = (f"motion refused: {exc}", 1)

            def begin(prepared: Any, refused: Callable[[PyclikError], None]) -> None:
                try:
                    outputs.status(loop.begin(prepared, time.monotonic()))
                except PyclikError as exc:
                    refused(exc)

            def prepare(
                motion: Motion | Path, refused: Callable[[PyclikError], None] = refuse
            ) -> None:
                # A copy: the worker must not see the measurement change under it.
                measured = None if loop.measured is None else loop.measured.copy()

                def work() -> Any:
                    loaded = motion if isinstance(motion, Motion) else read_motion(motion)
                    return loop.prepare(loaded, measured)

                jobs.submit(work, lambda prepared: begin(prepared, refused), refused)

            def on_joint_state(message: Any, info: dict[str, int]) -> None:
                try:
                    loop.joint_state(
                        list(message.name), message.position, _received(info, time.monotonic())
                    )
                except PyclikError as exc:
                    outputs.status(f"joint state rejected: {exc}", "error", repeat_key="feedback")

            def report(ended: EndedMotion) -> None:
                # A clamp that acted is worth a warning even on a finished motion: the
                # solver let a command out of the limits.
                level = "info" if ended.finished and not ended.clamped else "warn"

                def reported(line: str) -> None:
                    nonlocal ending
                    outputs.status(line, level)
                    if exit_after:
                        ending = (f"{ended.outcome} {ended.name}", 0 if ended.succeeded else 1)

                def not_reported(exc: PyclikError) -> None:
                    nonlocal ending
                    outputs.status(f"{ended.outcome}; no report: {exc}", "error")
                    if exit_after:
                        ending = (f"{ended.outcome} {ended.name}, no report", 1)

                jobs.submit(ended.report, reported, not_reported)

            def on_timer() -> None:
                nonlocal pending
                for message, info in _take_waiting(joint_states):
                    on_joint_state(message, info)
                now = time.monotonic()
                output = loop.cycle(now)
                outputs.cycle(output)
                if browser is not None and loop.measured is not None:
                    browser.publish(now, _view_samples(loop, loop.measured, output))
                if output.ended is not None:
                    report(output.ended)
                jobs.deliver()
                if pending is not None and loop.measured is not None and not loop.holding:
                    motion, pending = pending, None
                    prepare(motion, refuse_and_end if exit_after else refuse)

            def on_start_motion(message: Any) -> None:
                # A running motion is the reason to refuse, whatever else the request has.
                try:
                    loop.check_idle(message.data)
                except PyclikError as exc:
                    refuse(exc)
                    return
                prepare(Path(message.data))

            # Before the subscriptions and the timer: the first cycle must not compile.
            warm_up = loop.warm_up()
            if view is not None:
                from pyclik.view.browser import LiveView

                browser = LiveView(_view_models(loop), title=NODE_NAME, **view)
                outputs.status(f"view at {browser.url}")
            feedback = import_rclpy().create_node(f"{NODE_NAME}_feedback", context=node.context)
            # Never spun: on_timer takes what waits, so the callback is never called.
            joint_states = feedback.create_subscription(
                JointState, texts["joint_states_topic"], on_joint_state, qos_profile_sensor_data
            )
            node.create_subscription(String, "~/start_motion", on_start_motion, 10)
            node.create_timer(1.0 / settings.rate_hz, on_timer)
            # This thread spins the executor, so the loop runs under what it gets here.
            scheduling = ask_for_realtime(priority)
            outputs.status(
                f"ready: {loop.describe()} at {settings.rate_hz:g} Hz ({scheduling}), compiled "
                f"steps ready in {warm_up:.2f} s, joints {', '.join(loop.joint_names)}; "
                f"commands on {outputs.command_topic}; waiting for "
                f"{texts['joint_states_topic']}"
            )
            spin(node, (lambda: ending is not None) if exit_after else None)
        finally:
            jobs.close()
            if feedback is not None:
                feedback.destroy_node()
            if browser is not None:
                print(f"pyclik controller: {browser.close()}", file=sys.stderr)
            # The context may be shut down by now (SIGINT): keep the partial log, print the line.
            for line in loop.stop("interrupted") if loop is not None else []:
                print(f"pyclik controller: {line}", file=sys.stderr)
    if ending is None:
        return 0
    line, status = ending
    print(f"pyclik controller: {line}; --exit-after: exit status {status}", file=sys.stderr)
    return status
