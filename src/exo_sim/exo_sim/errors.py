"""Exceptions of exo_sim, raised at the boundary with a message that helps.

Every exception derives from :class:`SimError`, so the node can catch the package's
errors in one place and go to its safe state (zero torque, diagnostic ERROR).
"""

from __future__ import annotations

from exo_core.errors import ConfigError, ExoError


class SimError(ExoError):
    """Base class of every error raised by exo_sim.

    Raised directly when the plant cannot continue: the integration produced a
    non-finite state, so nothing may be published from it.
    """


class SimConfigError(SimError, ConfigError):
    """A plant, limit, watchdog or deadline-monitor setting is missing or out of range."""


class StateError(SimError):
    """A state handed to the plant (reset) is malformed, non-finite or outside its limits."""


class IntegrationError(SimError):
    """The dynamics returned, or the integrator produced, a non-finite state."""


class CommandRejected(SimError):  # noqa: N818 (the name the driver API uses)
    """A torque command was refused; ``reason`` says which field and why.

    Attributes:
        reason: Human-readable, specific cause (e.g. ``"effort[1] for 'knee' is nan"``),
            meant to be logged by the node verbatim.
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
