"""Hard limits on a tree's joint velocity: a box (:class:`JointBox`) or rows ``G v ≤ h``.

:mod:`~pyclik.limits.base` says what a limit is, :mod:`~pyclik.limits.box` holds the joint
box of :mod:`pyclik.control.bounds`, :mod:`~pyclik.limits.linear` fixed linear rows.
"""

from pyclik.limits.base import Box, Inequalities, Limit
from pyclik.limits.box import JointBox
from pyclik.limits.linear import LinearLimit

__all__ = ["Box", "Inequalities", "JointBox", "Limit", "LinearLimit"]
