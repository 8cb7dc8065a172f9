"""A latched fault shared by the threads of a driver (ROS-free).

The first fault latches, with its code and reason; later trips are recorded but do not
replace it; only `clear` removes it, and says what it removed. Every access takes the
lock, so a control thread that trips and a service thread that clears never race.
"""

from __future__ import annotations

import enum
import threading
from collections import deque
from dataclasses import dataclass
from typing import Final

#: Trips kept in `FaultLatch.history` (the first is the latched one).
HISTORY: Final = 32


class FaultCode(enum.Enum):
    """Why a driver went to its safe state (the value is published on /diagnostics)."""

    DEADLINE_STREAK = "deadline_streak"
    """Real time: too many control periods in a row with a late setpoint."""
    SETPOINT_EXPIRED = "setpoint_expired"
    """Real time: the setpoint in force is older than the command timeout."""
    LOOP_NEVER_CLOSED = "loop_never_closed"
    """Real time: commands arrive, but never stay fresh for long."""
    INTEGRATION = "integration_failed"
    """The simulation produced a non-finite state."""
    LOOP_DIED = "loop_died"
    """The control thread raised."""
    EMERGENCY_STOP = "emergency_stop"
    """The e-stop service was called or the e-stop state read True."""
    SECOND_SOURCE = "second_source"
    """A topic that must have one publisher has more (a second controller or driver)."""
    COMMAND_MISSING = "command_missing"
    """Lockstep: no command answered a state within the wall-time wait (a dead controller)."""
    SUPERVISOR_SILENT = "supervisor_silent"
    """The controller: references stopped coming (a dead or stalled supervisor)."""
    POSITION_LIMIT = "position_limit"
    """A measured joint position beyond the range of motion and its margin."""
    VELOCITY_LIMIT = "velocity_limit"
    """A measured joint velocity beyond the joint's limit."""
    NON_FINITE_STATE = "non_finite_state"
    """A measured position or velocity that is NaN or infinite."""
    OSCILLATION = "oscillation"
    """Sustained oscillation of a joint (the loop-delay instability, docs/SAFETY.md)."""
    DRIVE_FAULT = "drive_fault"
    """A drive reported a fault (EMCY, statusword fault bit) or left OPERATION ENABLED."""
    DRIVE_LOST = "drive_lost"
    """A drive's heartbeat stopped (no heartbeat within the heartbeat timeout)."""
    BUS_ERROR = "bus_error"
    """The CAN bus failed: a send or receive error of python-can, bus-off, a closed bus."""
    PDO_MISSING = "pdo_missing"
    """A drive's TPDO did not follow the SYNC (more periods in a row than allowed)."""


@dataclass(frozen=True)
class Fault:
    """One trip: its code, the reason to show, and when (the caller's clock, s)."""

    code: FaultCode
    reason: str
    at_s: float


class FaultLatch:
    """The driver's latched fault."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._fault: Fault | None = None
        self._history: deque[Fault] = deque(maxlen=HISTORY)
        self._count = 0

    def trip(self, code: FaultCode, reason: str, at_s: float) -> bool:
        """Latch a fault unless one is latched; True when this call latched it."""
        fault = Fault(code, reason, at_s)
        with self._lock:
            self._history.append(fault)
            if self._fault is not None:
                return False
            self._fault = fault
            self._count += 1
            return True

    @property
    def count(self) -> int:
        """Faults latched since start.

        Published, so that a reader can tell a fault reported before a reset from a new one.
        """
        with self._lock:
            return self._count

    @property
    def fault(self) -> Fault | None:
        """The latched fault, or None."""
        with self._lock:
            return self._fault

    @property
    def active(self) -> bool:
        """True while a fault is latched."""
        with self._lock:
            return self._fault is not None

    def clear(self) -> Fault | None:
        """Remove the latched fault; return it (None if there was none)."""
        with self._lock:
            fault, self._fault = self._fault, None
            return fault

    def history(self) -> list[Fault]:
        """The last HISTORY trips, oldest first (latched or not)."""
        with self._lock:
            return list(self._history)
