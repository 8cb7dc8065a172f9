"""Exceptions of exo_control, raised at the boundary with a message that helps."""

from __future__ import annotations


class ExoControlError(Exception):
    """Base class of every error raised by exo_control."""


class ConfigError(ExoControlError):
    """A robot, gain, limit or scenario file is missing, malformed or out of range."""


class ModelError(ExoControlError):
    """The leg model was asked for something it cannot give (bad posture, size, frame)."""


class KinematicsError(ModelError):
    """A foot pose is out of reach, or a kinematic input is not finite."""


class ControlError(ExoControlError):
    """The control law was handed inputs it must refuse (NaN, wrong length, unknown joint)."""


class TransitionError(ExoControlError):
    """The supervisor was asked for a mode change its transition table does not allow."""


class AnalysisError(ExoControlError):
    """A bag is missing, unreadable or lacks the topics an analysis needs."""


class BringupError(ExoControlError):
    """A node could not be started, did not come up, or died."""
