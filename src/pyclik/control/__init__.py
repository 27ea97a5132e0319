"""CLIK control: inverse solvers, secondary objectives, the step, its compiled twin, safety.

:mod:`~pyclik.control.controller` is the readable reference step (eq. 6–7);
:mod:`~pyclik.control.compiled` is the same step in numba, held to it by tests.
Hard joint constraints: :mod:`~pyclik.control.bounds` (the per-step velocity box),
:mod:`~pyclik.control.sns` (SNS, numpy reference), :mod:`~pyclik.control.compiled_sns`
(its numba kernel) and :mod:`~pyclik.control.qp` (the weighted QP route through daqp).
:mod:`~pyclik.control.ik` iterates the compiled SNS step to solve positional IK.
"""
