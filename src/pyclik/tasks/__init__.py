"""Tasks on a kinematic tree: each an error, its Jacobian, a gain and a weight.

:mod:`~pyclik.tasks.base` says what a task is and holds the registry that binds each kind to
its compiled kernel; one file per task: :mod:`~pyclik.tasks.frame` (the pose, position or
orientation of a frame), :mod:`~pyclik.tasks.relative_frame` (frame B in frame A),
:mod:`~pyclik.tasks.com` (the centre of mass), :mod:`~pyclik.tasks.joint` (chosen joints),
:mod:`~pyclik.tasks.posture` (every joint) and :mod:`~pyclik.tasks.contact` (a foot or a
point held where it touches, a stack's hard constraint). Importing this package registers them.
"""

from pyclik.tasks.base import Task, register_task, registered_kinds
from pyclik.tasks.com import ComTask
from pyclik.tasks.contact import ContactTask
from pyclik.tasks.frame import FrameTask
from pyclik.tasks.joint import JointTask
from pyclik.tasks.posture import PostureTask
from pyclik.tasks.relative_frame import RelativeFrameTask

__all__ = [
    "ComTask",
    "ContactTask",
    "FrameTask",
    "JointTask",
    "PostureTask",
    "RelativeFrameTask",
    "Task",
    "register_task",
    "registered_kinds",
]
