"""ContactTask: a frame held where it touches the ground, for a stack's hard constraints.

A contact is a frame task held at a fixed target, its pose where the foot stands: a foot
flat on the ground holds all six rows (:data:`FLAT`), a point contact the three position
rows (:data:`POINT`). As a task it is a :class:`~pyclik.tasks.frame.FrameTask` (its error,
Jacobian, compiled rows and curvature compensation are the frame task's); what makes it a
contact is where the stack puts it: in ``Stack(constraints=…)``, the equality rows every
level is solved under (SNS: its first level; the QP: equality constraints, not a cost), as
PlaCo and TSID hold contacts and unlike pink's and mink's weighted foot tasks.

Its gain closes the loop on drift: ``J v = K_p e`` with ``e`` the foot's pose error from
where it was put down, so that what rounding and the curvature of a period leave is pulled
back rather than summed.
"""

from __future__ import annotations

from pyclik._validation import as_choice
from pyclik.robot.configuration import Configuration
from pyclik.tasks.frame import FrameTask

FLAT = "flat"
"""A foot flat on the ground: its pose is held, six rows."""

POINT = "point"
"""A point contact: its position is held, three rows; it may roll about it."""

CONTACT_KINDS = (FLAT, POINT)
"""The kinds of contact."""

DEFAULT_CONTACT_GAIN = 50.0
"""K_p of a contact's drift feedback [1/s]: half the 100 Hz loop's rate, well inside its
stability bound (K_p dt < 2) and fast enough that a drift decays within a tenth of a second."""


class ContactTask(FrameTask):
    """Frame ``frame`` held at ``target``: a flat foot (pose) or a point contact (position).

    Args:
        frame: The contact frame's name in the tree (a sole, a fingertip).
        target: Its pose in the world where it touches, (4, 4) rigid [m]; a point contact
            reads the position only; None: the identity until :meth:`set_target`.
            :meth:`at` takes it from a configuration.
        contact: :data:`FLAT` (default) or :data:`POINT`.
        gain: K_p of the drift feedback [1/s], one value or one per row.
        name: The contact's name in messages, default ``frame`` and ``contact``.

    Raises:
        InvalidInputError: An unknown ``contact``, a target that is not rigid, gains of the
            wrong size or sign.
    """

    def __init__(
        self,
        frame: str,
        target: object,
        *,
        contact: str = FLAT,
        gain: object = DEFAULT_CONTACT_GAIN,
        name: str | None = None,
    ) -> None:
        self.contact = as_choice(f"ContactTask({frame!r}).contact", contact, CONTACT_KINDS)
        super().__init__(
            frame,
            target,
            rows="pose" if self.contact == FLAT else "position",
            gain=gain,
            name=name or f"{frame} {self.contact} contact",
        )

    @classmethod
    def at(
        cls,
        configuration: Configuration,
        frame: str,
        *,
        contact: str = FLAT,
        gain: object = DEFAULT_CONTACT_GAIN,
        name: str | None = None,
    ) -> ContactTask:
        """The contact of ``frame`` where it is at ``configuration``.

        Raises:
            InvalidInputError: The tree has no frame ``frame``; the message names it.
        """
        probe = cls(frame, None, contact=contact, gain=gain, name=name)
        probe.check(configuration.tree)
        probe.set_target(configuration.frame_pose(frame))
        return probe
