"""ROS 2 front end: the controller node and a simulated inner loop (Section VI).

Only :mod:`pyclik.ros.controller` and :mod:`pyclik.ros.sim_hw` use rclpy, and they
import it when a node starts, through :func:`import_rclpy`, so ``import pyclik`` works
without the ``[ros]`` extra. :mod:`pyclik.ros.arms`, :mod:`pyclik.ros.loop` (an arms
file's loop), :mod:`pyclik.ros.stack_file` and :mod:`pyclik.ros.tree_loop` (one tree's
loop) are pure Python.
"""

from __future__ import annotations

import os
from types import ModuleType

from pyclik.errors import PyclikError

RMW_IMPLEMENTATION = "rmw_fastrtps_cpp"
"""The middleware of the ``[ros]`` extra (``ros-jazzy-rmw-fastrtps-cpp``)."""


def import_rclpy() -> ModuleType:
    """Import rclpy from the ``ros-jazzy-*`` wheels, or say how to install them.

    The wheels find their shared libraries by themselves (their ``.pth`` hook re-executes
    Python once with ``LD_LIBRARY_PATH`` set), so the only variable set here is
    ``RMW_IMPLEMENTATION``, and only if the caller has not chosen one: the extra ships
    Fast DDS alone.

    Raises:
        PyclikError: rclpy or its libraries are missing.
    """
    os.environ.setdefault("RMW_IMPLEMENTATION", RMW_IMPLEMENTATION)
    try:
        import rclpy
    except ImportError as exc:
        raise PyclikError(
            f"pyclik ros needs ROS 2 Jazzy's Python packages, which are not installed ({exc}); "
            "install them with: pip install 'pyclik[ros]'"
        ) from exc
    return rclpy
