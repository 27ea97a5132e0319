"""Robot models and their kinematics.

:mod:`~pyclik.robot.chain` holds :class:`~pyclik.robot.chain.SerialChain` (joint placements,
axes and limits, built from DH tables), :mod:`~pyclik.robot.kinematics` its forward
kinematics, geometric Jacobian and manipulability.
"""
