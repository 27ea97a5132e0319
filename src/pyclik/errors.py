"""The exception tree of pyclik.

Every error pyclik raises on purpose derives from :class:`PyclikError`, so a caller can
catch the library's complaints in one place and let genuine bugs propagate.
"""

from __future__ import annotations


class PyclikError(Exception):
    """Base class of every error raised by pyclik."""


class InvalidInputError(PyclikError, ValueError):
    """An argument has the wrong shape, type, value or is not finite.

    The message names the argument, what was expected and what was given.
    """


class UnreachableError(InvalidInputError):
    """A desired pose lies outside what the chain can reach."""


class NotARotationError(InvalidInputError):
    """A matrix given as a rotation is not close enough to SO(3) to be projected onto it."""


class ConfigError(PyclikError):
    """A configuration file (model, simulation) is missing, malformed or inconsistent.

    The message names the file, the key and what was expected.
    """


class UrdfError(ConfigError):
    """A URDF document cannot be read as a serial chain (:mod:`pyclik.robot.urdf`).

    Malformed XML, a malformed number or missing attribute, an unknown link, a tip that is
    not below the base, or a joint pyclik does not model (mimic, floating, planar). The
    message names the document and the link or joint.
    """


class StudyError(PyclikError):
    """A tuning study cannot be opened, is locked, is missing or differs from the one asked for.

    Raised by :func:`pyclik.tuning.tune` and :func:`pyclik.tuning.load_study`: the storage URL
    does not open or is locked, no study has the name, or the stored one was run with another
    search space, objectives or task.
    """


class SingularityError(PyclikError):
    """A computation needs a full-rank Jacobian and the configuration is singular."""


class NumericalError(PyclikError):
    """A computation produced a non-finite value (for instance a diverging simulation)."""


class SafetyError(PyclikError):
    """The ROS outer loop refused a measurement or a motion (:mod:`pyclik.control.safety`).

    For instance a joint state with missing, non-finite or out-of-range joints, or a motion
    whose start is far from the measured pose. The message names what was refused and why.
    """


class PreflightError(InvalidInputError):
    """A run refused before it started, by ``strict=True``, for what its checks found.

    The message lists every warning of :func:`pyclik.sim.checks.preflight`.
    """


class ClusterError(PyclikError):
    """Work cannot go out to a Ray cluster (:mod:`pyclik.cluster`).

    Ray is not installed (the message names the extra that brings it), the address is
    malformed or unreachable, or Ray refused the connection; the message says which.
    """


class PyclikWarning(UserWarning):
    """Base class of every warning issued by pyclik, for ``warnings.filterwarnings``."""


class PreflightWarning(PyclikWarning):
    """A run's settings will not do what they look like (:mod:`pyclik.sim.checks`)."""


class GainWarning(PreflightWarning):
    """``K_p·dt`` is too high for the control rate: the discrete loop overshoots or diverges."""


class StartOutsideLimitsWarning(PreflightWarning):
    """A joint of the start configuration q0 is past its position limits."""


class FarStartWarning(PreflightWarning):
    """The trajectory does not start at the tool's pose at q0."""


class NoVelocityLimitWarning(PreflightWarning):
    """A hard solver without velocity limits drives a plant whose joints lag their references."""
