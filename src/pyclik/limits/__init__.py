"""Hard limits on a tree's joint velocity: a box (:class:`JointBox`) or rows ``G v ≤ h``.

:mod:`~pyclik.limits.base` says what a limit is, :mod:`~pyclik.limits.box` holds the joint
box of :mod:`pyclik.control.bounds`, :mod:`~pyclik.limits.linear` fixed linear rows,
:mod:`~pyclik.limits.support_polygon` the centre of mass inside the feet's polygon,
:mod:`~pyclik.limits.collision` the links' collision shapes apart.
Importing this package registers the kinds of the limits that give rows.
"""

from pyclik.limits.base import Box, Inequalities, Limit, register_limit, registered_limit_kinds
from pyclik.limits.box import JointBox
from pyclik.limits.collision import CollisionLimit
from pyclik.limits.linear import LinearLimit
from pyclik.limits.support_polygon import SupportPolygon

__all__ = [
    "Box",
    "CollisionLimit",
    "Inequalities",
    "JointBox",
    "Limit",
    "LinearLimit",
    "SupportPolygon",
    "register_limit",
    "registered_limit_kinds",
]
