"""How the suite's tests are shared between pytest-xdist's workers (``--dist loadgroup``)."""

import pytest

ROS_NODES_GROUP = "ros_nodes"
"""The group of the tests that launch ROS nodes (``tests/ros/test_e2e_*.py``)."""


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each file's tests in one group, as ``--dist loadfile`` would; the ROS nodes' in one.

    A file's tests stay on one worker, so its module fixtures are built once. The tests
    that launch ROS nodes run one after another: each starts a controller and a simulated
    hardware whose threads ask for ``SCHED_FIFO``, and two such pairs side by side on the
    2-core machines held each other's physics tens of milliseconds, past what the twin's
    limit margin allows for.
    """
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        launches_nodes = item.path.parent.name == "ros" and item.path.name.startswith("test_e2e_")
        group = ROS_NODES_GROUP if launches_nodes else str(item.path)
        item.add_marker(pytest.mark.xdist_group(group))
