"""Exceptions of exo_control, raised at the boundary with a message that helps.

Every one derives from `exo_core.errors.ExoError`; the errors shared with the other
packages (ConfigError, ModelError, KinematicsError) live in exo_core.
"""

from __future__ import annotations

from exo_core.errors import ExoError


class ExoControlError(ExoError):
    """Base class of the errors only exo_control raises."""


class ControlError(ExoControlError):
    """The control law was handed inputs it must refuse (NaN, wrong length, unknown joint)."""


class TransitionError(ExoControlError):
    """The supervisor was asked for a mode change its transition table does not allow."""


class AnalysisError(ExoControlError):
    """A bag is missing, unreadable or lacks the topics an analysis needs."""


class BringupError(ExoControlError):
    """A node could not be started, did not come up, or died."""
