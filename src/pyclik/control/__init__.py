"""CLIK control: inverse solvers, secondary objectives, the step, its compiled twin, safety.

:mod:`~pyclik.control.controller` is the readable reference step (eq. 6–7);
:mod:`~pyclik.control.compiled` is the same step in numba, held to it by tests.
"""
