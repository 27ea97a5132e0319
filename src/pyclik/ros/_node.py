"""What both nodes do alike: start a node, read its parameters, spin until signalled."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from typing import Any

from pyclik.errors import ConfigError, InvalidInputError
from pyclik.ros import import_rclpy


@contextlib.contextmanager
def open_node(name: str, ros_args: list[str], overrides: dict[str, str]) -> Iterator[Any]:
    """A node in a context of its own, destroyed and shut down on leaving.

    Args:
        name: Node name.
        ros_args: Arguments after ``--ros-args`` (``-p name:=value``, ``--params-file``).
        overrides: Parameters given by pyclik's own options, which beat ``ros_args``.

    Raises:
        ConfigError: rcl refused ``ros_args`` (a parameter file it cannot read or parse).
    """
    rclpy = import_rclpy()
    # Both signals stop the node, which cleans up (the controller writes a running motion's
    # log): KeyboardInterrupt while it starts, a request spin() takes (see there) while it
    # runs; SIGINT also where the parent started us ignoring it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    context = rclpy.context.Context()
    _init(rclpy, ros_args, context)
    parameters = [rclpy.parameter.Parameter(key, value=value) for key, value in overrides.items()]
    node = rclpy.create_node(name, context=context, parameter_overrides=parameters)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _init(rclpy: Any, ros_args: list[str], context: Any) -> None:
    """``rclpy.init`` of ``context`` with ``ros_args``; rcl's refusal as one ConfigError.

    Before it refuses, rcl logs a line of its own on stderr ("Failed to parse global
    arguments"), which would precede pyclik's: what rcl writes during init is held, and
    passed on only when init succeeds.

    Raises:
        ConfigError: rcl refused ``ros_args``.
    """
    stderr = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=["pyclik", "--ros-args", *ros_args], context=context)
        except rclpy.impl.implementation_singleton.rclpy_implementation.RCLError as exc:
            raise ConfigError(f"ROS arguments: {_rcl_message(exc)}") from exc
        finally:
            os.dup2(stderr, 2)
            os.close(stderr)
        held.seek(0)
        os.write(2, held.read())


def _rcl_message(error: Exception) -> str:
    """The complaint of rcl on one line, without its source locations (``, at /…/file.c:123``)."""
    text = re.sub(r",? at /\S+:\d+", "", str(error)).removeprefix("failed to initialize rcl: ")
    return " ".join(text.split())


def declare_parameters(node: Any, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare ``defaults`` as parameters and return their values, checked against the types.

    A parameter whose default is a number accepts an int or a float (ROS would refuse
    ``rate_hz:=200`` for a float); the others must keep the default's type.

    Raises:
        InvalidInputError: Naming the parameter, the expected type and the value.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    loose = ParameterDescriptor(dynamic_typing=True)
    values = {}
    for name, default in defaults.items():
        value = node.declare_parameter(name, default, loose).value
        number = isinstance(default, int | float) and not isinstance(default, bool)
        if number and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise InvalidInputError(f"parameter {name}: expected a number, got {value!r}")
        if not number and not isinstance(value, type(default)):
            raise InvalidInputError(
                f"parameter {name}: expected a {type(default).__name__}, got {value!r}"
            )
        values[name] = value
    return values


REALTIME_PRIORITY = 50
"""``SCHED_FIFO`` priority the nodes' real-time threads ask for: ros2_control's controller
manager's default."""


def check_priority(parameter: str, priority: int) -> int:
    """``priority`` if it is 0 (ordinary scheduling) to 99 (``SCHED_FIFO``).

    Raises:
        InvalidInputError: Naming ``parameter`` and the value.
    """
    if not 0 <= priority <= 99:
        raise InvalidInputError(
            f"parameter {parameter}: expected 0 (ordinary scheduling) to 99, got {priority}"
        )
    return priority


def ask_for_realtime(priority: int) -> str:
    """Ask for ``SCHED_FIFO`` at ``priority`` for the calling thread; what it got, in words.

    The threads and processes it starts afterwards get ordinary scheduling back
    (``SCHED_RESET_ON_FORK``): only this thread preempts the rest of the machine. Where
    real-time scheduling is not permitted (no ``CAP_SYS_NICE``) or not Linux, the thread
    keeps ordinary scheduling and the words say why.
    """
    if priority == 0:
        return "ordinary scheduling"
    try:
        policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (OSError, AttributeError) as exc:  # not permitted, or not Linux
        return f"ordinary scheduling (SCHED_FIFO priority {priority} refused: {exc})"
    return f"SCHED_FIFO priority {priority}"


SPIN_TIMEOUT = 0.1
"""Longest wait for work [s] before :func:`spin` looks at its ``until`` again."""


def spin(node: Any, until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` until SIGINT or SIGTERM, or until ``until()`` is true.

    ``until`` and the signals are looked at after each piece of work the executor did (a
    timer's callback, a message), and at least every :data:`SPIN_TIMEOUT` seconds. A signal
    only asks the spin to end: the work under way finishes. Raised as KeyboardInterrupt, it
    could come inside rclpy's bindings, where pybind11 turns it into a RuntimeError ("Unable
    to convert call argument '0' to Python object" from ``take_message``) and the node would
    die with a traceback instead of cleaning up.
    """
    rclpy = import_rclpy()
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    with (
        _signals_ask_to_stop() as asked,
        contextlib.suppress(rclpy.executors.ExternalShutdownException),
    ):
        while node.context.ok() and not asked() and (until is None or not until()):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)


@contextlib.contextmanager
def _signals_ask_to_stop() -> Iterator[Callable[[], bool]]:
    """SIGINT and SIGTERM recorded, not raised, inside; whether one came, as a callable.

    Only the main thread receives signals (and may set their handlers): elsewhere, none.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    signals = (signal.SIGINT, signal.SIGTERM)
    came: list[int] = []
    before = [
        signal.signal(number, lambda number, _frame: came.append(number)) for number in signals
    ]
    try:
        yield lambda: bool(came)
    finally:
        for number, handler in zip(signals, before, strict=True):
            signal.signal(number, handler)
