"""ComTask: the centre of mass of the moving bodies at a target point.

The error is ``c_d − c`` [m] in the world frame and the Jacobian the tree's centre-of-mass
Jacobian (3, n_v): the mass-weighted mean of the bodies' point Jacobians. A tree without
inertials has no centre of mass and is refused when the stack is built.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_vector
from pyclik.errors import InvalidInputError
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.tasks.base import Curvature, Task, register_task
from pyclik.typing import FloatArray, IntArray


class ComTask(Task):
    """Drive the centre of mass to ``target``.

    Args:
        target: The target point in the world [m], (3,); default the origin until
            :meth:`set_target`.
        gain: K_p [1/s], one value or one per axis.
        weight: w > 0 against the other tasks of its level.
        name: The task's name in messages.

    Raises:
        InvalidInputError: A target that is not 3 finite values, gains of the wrong size
            or sign, a weight that is not positive.
    """

    kind = "com"
    curvature = Curvature.COM

    def __init__(
        self,
        target: object = None,
        *,
        gain: object = 1.0,
        weight: float = 1.0,
        name: str = "centre of mass",
    ) -> None:
        super().__init__(name, 3, gain, weight)
        self.target: FloatArray = np.zeros(3)
        if target is not None:
            self.set_target(target)

    def set_target(self, point: object) -> None:
        """Set the target point [m], (3,)."""
        self.target = as_vector(f"task {self.name!r}: target [m]", point, 3)

    def check(self, tree: KinematicTree) -> None:
        """Raise if the task cannot run on ``tree`` (:meth:`Task.check`)."""
        try:
            tree.check_mass()
        except InvalidInputError as exc:
            raise InvalidInputError(f"task {self.name!r}: {exc}") from None

    def columns(self, tree: KinematicTree) -> IntArray:
        """The columns of ``v`` that can move the task (:meth:`Task.columns`)."""
        moving = [j for j in range(tree.joint_count) if tree.body_masses[j] > 0.0]
        columns = {tree.joint_offset + j for j in moving}
        for j in moving:
            parent = int(tree.joint_parents[j])
            while parent >= 0:
                columns.add(tree.joint_offset + parent)
                parent = int(tree.joint_parents[parent])
        columns.update(range(tree.joint_offset))
        return np.array(sorted(columns), dtype=np.int64)

    def error(self, configuration: Configuration) -> FloatArray:
        """The error e (:meth:`Task.error`)."""
        result: FloatArray = self.target - configuration.center_of_mass()
        return result

    def jacobian(self, configuration: Configuration) -> FloatArray:
        """The Jacobian J (:meth:`Task.jacobian`)."""
        return configuration.com_jacobian()

    def displacement(self, before: Configuration, after: Configuration) -> FloatArray:
        """The centre of mass's motion from ``before`` to ``after`` (:meth:`Task.displacement`)."""
        result: FloatArray = after.center_of_mass() - before.center_of_mass()
        return result

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers ``fill`` reads (:meth:`Task.kernel_ints`)."""
        return ()

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """No frame: ``fill`` reads the joints' poses (:meth:`Task.kernel_frames`)."""
        return ()

    def kernel_floats(self) -> FloatArray:
        """The floats ``fill`` reads: the target (:meth:`Task.kernel_floats`)."""
        return self.target.copy()


@inline_jit
def fill(
    kinematics: Any, ints: IntArray, floats: FloatArray, jacobian: FloatArray, error: FloatArray
) -> None:
    """The task's rows of ``J`` and ``e`` (:mod:`pyclik.tasks.base`); floats: the target."""
    _, floating, parents, axes, _, masses, coms, joint_poses, _, scratch, _ = kinematics
    centre = scratch[0, :3]
    kernels.center_of_mass(floating, masses, coms, joint_poses, centre)
    for a in range(3):
        error[a] = floats[a] - centre[a]
    kernels.com_jacobian(floating, parents, axes, masses, coms, joint_poses, jacobian, scratch[0])


register_task(ComTask.kind, __name__)
