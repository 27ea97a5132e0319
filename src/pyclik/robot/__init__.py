"""Robot models and their kinematics.

:mod:`~pyclik.robot.chain` holds :class:`~pyclik.robot.chain.SerialChain` (joint placements,
axes and limits, built from DH tables), :mod:`~pyclik.robot.kinematics` its forward
kinematics, geometric Jacobian and manipulability. :mod:`~pyclik.robot.tree` holds
:class:`~pyclik.robot.tree.KinematicTree` (joints, frames and inertials of a tree-shaped
robot, from a URDF or from chains on one base), :mod:`~pyclik.robot.tree_kernels` its
compiled kinematics and :mod:`~pyclik.robot.tree_reference` their numpy reference;
:mod:`~pyclik.robot.stance` a standing start (an SRDF's reference configuration, placed on
the ground). :mod:`~pyclik.robot.collision` holds the links' collision shapes (capsules,
spheres, boxes) and the pairs to check, :mod:`~pyclik.robot.collision_kernels` their
compiled placement in the world, :mod:`~pyclik.robot.meshes` the capsules fitted to
collision meshes.
"""
