"""Fixtures of the end-to-end tests over real DDS: a launcher and a client node per test."""

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ros_e2e import Client, Launcher, launched


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[Launcher]:
    with launched(tmp_path) as launcher:
        yield launcher


@pytest.fixture
def client(ros: Launcher, monkeypatch: pytest.MonkeyPatch) -> Iterator[Client]:
    """A client node in the launcher's domain."""
    for name in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        monkeypatch.delenv(name, raising=False)
    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        monkeypatch.setenv(name, ros.env[name])
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node: Any = rclpy.create_node("pyclik_test_client", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield Client(node, executor)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
