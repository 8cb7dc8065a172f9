"""Exceptions shared by every package of the stack, raised at the boundary with a message.

`ExoError` is the one base: each package derives its own errors from it (exo_control's
`ExoControlError`, exo_sim's `SimError`), so a node's `main()` can refuse a bad
configuration in one place whatever raised it.
"""

from __future__ import annotations


class ExoError(Exception):
    """Base class of every error raised by the exoskeleton stack."""


class ConfigError(ExoError):
    """A robot, gain, limit, graph or scenario setting is missing, malformed or out of range."""


class ModelError(ExoError):
    """The leg model was asked for something it cannot give (bad posture, size, frame)."""


class KinematicsError(ModelError):
    """A foot pose is out of reach, or a kinematic input is not finite."""


class JointOrderError(ExoError):
    """Joint names that do not match the model's (count, duplicates, unknown names).

    Attributes:
        reason: what does not match, meant to be logged verbatim.
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class TimingError(ExoError):
    """A latency or clock value handed to the timing helpers is malformed (negative, NaN)."""
