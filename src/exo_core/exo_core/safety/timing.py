"""Deadline monitoring and a drift-free simulated clock for the joint driver.

In real-time mode the driver publishes the joint state each control period and expects
the controller's torque command, computed from that state, back within the period.
docs/PAPERS.md (loop-rate and delay table, the paper's gains Kp = 80, 80, 50 and
Kd = 12, 12, 2 of Section 6): at 1 ms with 0 to 0.5 ms of state-to-command latency the
error settles to about 1e-9 rad; with one full period of latency the loop oscillates,
with two it diverges. A streak of missed deadlines is therefore a safety fault, not a
performance figure.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from exo_core.errors import ConfigError, TimingError

NS_PER_S = 1_000_000_000
"""Nanoseconds per second."""


class DeadlineStatus(enum.Enum):
    """Health of the control loop's timing, as reported after each period."""

    OK = "ok"
    """No miss in the current streak and the windowed miss ratio within its bound."""
    DEGRADED = "degraded"
    """The last period missed (streak within the limit) or the windowed miss ratio
    exceeds its bound: warn, keep running."""
    FAULT = "fault"
    """The miss streak exceeded the limit: a safety fault, latched until reset()."""


class LatencySummary(NamedTuple):
    """Percentiles of the state-to-command latency over the stored window (s).

    Attributes:
        n_samples: Number of samples the figures are computed from.
        p50_s: Median latency (s).
        p99_s: 99th percentile (s).
        p999_s: 99.9th percentile (s).
        max_s: Largest latency in the window (s).
    """

    n_samples: int
    p50_s: float
    p99_s: float
    p999_s: float
    max_s: float


class LatencyStats:
    """Latency samples in a preallocated ring buffer, with percentiles on demand.

    :meth:`add` is O(1) and allocation-free (control-loop side); :meth:`summary` sorts
    a copy of the window (diagnostics side, at a low rate). Percentiles use numpy's
    default linear interpolation, the same as ``numpy.percentile``.
    """

    def __init__(self, capacity: int) -> None:
        """Create an empty buffer.

        Args:
            capacity: Number of most recent samples kept; positive.

        Raises:
            ConfigError: If capacity is not a positive integer.
        """
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ConfigError(f"capacity must be a positive integer, got {capacity!r}")
        self._buf_s = np.zeros(capacity)
        self._capacity = capacity
        self._next = 0
        self._count = 0

    @property
    def capacity(self) -> int:
        """Maximum number of samples kept."""
        return self._capacity

    @property
    def count(self) -> int:
        """Number of samples currently kept (at most capacity)."""
        return self._count

    def add(self, latency_s: float) -> None:
        """Store one latency sample, overwriting the oldest once full.

        Args:
            latency_s: Latency (s), finite and non-negative.

        Raises:
            TimingError: If the latency is negative or not finite.
        """
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise TimingError(f"latency_s must be finite and non-negative, got {latency_s}")
        self._buf_s[self._next] = latency_s
        self._next = (self._next + 1) % self._capacity
        if self._count < self._capacity:
            self._count += 1

    def samples_s(self) -> npt.NDArray[np.float64]:
        """Return a copy of the kept samples, oldest first (s)."""
        if self._count < self._capacity:
            return self._buf_s[: self._count].copy()
        return np.concatenate((self._buf_s[self._next :], self._buf_s[: self._next]))

    def summary(self, last: int | None = None) -> LatencySummary | None:
        """Return p50, p99, p99.9 and max over the kept samples, or None if empty.

        Args:
            last: Only the `last` most recent samples (a cheap view for a periodic
                diagnostic); None: every kept sample.
        """
        if self._count == 0:
            return None
        n = self._count if last is None else max(1, min(int(last), self._count))
        if n == self._count:
            window = self._buf_s[: self._count]
        else:
            window = self._buf_s[(self._next - n + np.arange(n)) % self._capacity]
        p50, p99, p999 = np.percentile(window, (50.0, 99.0, 99.9)).tolist()
        return LatencySummary(n, p50, p99, p999, float(window.max()))

    def clear(self) -> None:
        """Drop every sample."""
        self._next = 0
        self._count = 0


class DeadlineCounters(NamedTuple):
    """Counters of a DeadlineMonitor since its last reset.

    Attributes:
        periods: Periods recorded.
        on_time: Commands that arrived before the deadline.
        late: Commands that arrived, but at or after the deadline.
        missing: Periods with no command for the published state.
        consecutive_misses: Length of the current streak of late or missing periods.
        longest_streak: Longest streak of misses seen.
        window_miss_ratio: Fraction of misses among the last ``window`` periods.
    """

    periods: int
    on_time: int
    late: int
    missing: int
    consecutive_misses: int
    longest_streak: int
    window_miss_ratio: float


class DeadlineMonitor:
    """Classifies each control period as on time, late or missing, and rates the loop.

    Each period the driver calls :meth:`record` with the state-to-command latency of the
    command computed from the state it published (None if no such command arrived).
    A command is on time when ``latency_s < deadline_s`` (the period unless narrowed:
    arriving a full period later means it is applied a period late).

    Status rules, in order:

    * FAULT once the streak of consecutive misses exceeds ``max_consecutive_misses``;
      latched until :meth:`reset` (a safety fault).
    * DEGRADED if the last period missed, or if more than ``max_miss_ratio`` of the last
      ``window`` periods missed.
    * OK otherwise.
    """

    def __init__(
        self,
        period_s: float,
        max_consecutive_misses: int,
        max_miss_ratio: float,
        window: int,
        *,
        deadline_s: float | None = None,
        latency_capacity: int | None = None,
    ) -> None:
        """Create a monitor with empty counters.

        Args:
            period_s: Control period (s), positive.
            max_consecutive_misses: Longest tolerated streak of misses (0 makes any miss
                a fault).
            max_miss_ratio: Tolerated fraction of misses over the window, in [0, 1].
            window: Number of recent periods the miss ratio is computed over, positive.
            deadline_s: Latency bound of an on-time sample (s), positive; period_s if
                None. A round trip that must close within its period uses at most the
                period (docs/PAPERS.md: up to 0.5 ms at 1 ms is safe for a torque loop
                through the graph); the joint driver watches the age of the setpoint it
                closes its own law on, a few periods.
            latency_capacity: Samples kept by :attr:`latency`; ``window`` if None.

        Raises:
            ConfigError: If a parameter is out of range.
        """
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ConfigError(f"period_s must be positive and finite, got {period_s}")
        if (
            isinstance(max_consecutive_misses, bool)
            or not isinstance(max_consecutive_misses, int)
            or max_consecutive_misses < 0
        ):
            raise ConfigError(
                f"max_consecutive_misses must be a non-negative integer, "
                f"got {max_consecutive_misses!r}"
            )
        if not (math.isfinite(max_miss_ratio) and 0.0 <= max_miss_ratio <= 1.0):
            raise ConfigError(f"max_miss_ratio must be in [0, 1], got {max_miss_ratio}")
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ConfigError(f"window must be a positive integer, got {window!r}")
        deadline = period_s if deadline_s is None else deadline_s
        if not (math.isfinite(deadline) and deadline > 0.0):
            raise ConfigError(f"deadline_s must be positive and finite, got {deadline_s}")
        self._period_s = period_s
        self._deadline_s = deadline
        self._max_streak = max_consecutive_misses
        self._max_ratio = max_miss_ratio
        self._window = window
        self._missed = np.zeros(window, dtype=np.bool_)
        self.latency = LatencyStats(window if latency_capacity is None else latency_capacity)
        """Latencies of the commands that arrived (on time or late)."""
        self._reset_counters()

    def _reset_counters(self) -> None:
        self._missed.fill(False)
        self._slot = 0
        self._filled = 0
        self._window_misses = 0
        self._periods = 0
        self._on_time = 0
        self._late = 0
        self._missing = 0
        self._streak = 0
        self._longest_streak = 0
        self._status = DeadlineStatus.OK

    @property
    def period_s(self) -> float:
        """Control period (s)."""
        return self._period_s

    @property
    def deadline_s(self) -> float:
        """Latency bound of an on-time command (s)."""
        return self._deadline_s

    @property
    def status(self) -> DeadlineStatus:
        """Status after the last recorded period (OK before any)."""
        return self._status

    def record(self, latency_s: float | None) -> DeadlineStatus:
        """Record one control period and return the loop's status.

        Args:
            latency_s: State-to-command latency (s) of the command computed from the
                state published this period, or None if none arrived in time to count.

        Returns:
            The status after this period (FAULT stays FAULT until reset()).

        Raises:
            TimingError: If the latency is negative or not finite.
        """
        if latency_s is None:
            missed = True
            self._missing += 1
        else:
            self.latency.add(latency_s)  # validates
            missed = latency_s >= self._deadline_s
            if missed:
                self._late += 1
            else:
                self._on_time += 1
        self._periods += 1

        # Ring of the last `window` outcomes, with a running count of misses.
        if self._filled == self._window:
            self._window_misses -= int(self._missed[self._slot])
        else:
            self._filled += 1
        self._missed[self._slot] = missed
        self._window_misses += int(missed)
        self._slot = (self._slot + 1) % self._window

        if missed:
            self._streak += 1
            self._longest_streak = max(self._longest_streak, self._streak)
        else:
            self._streak = 0

        if self._status is DeadlineStatus.FAULT or self._streak > self._max_streak:
            self._status = DeadlineStatus.FAULT
        elif missed or self._window_misses > self._max_ratio * self._filled:
            self._status = DeadlineStatus.DEGRADED
        else:
            self._status = DeadlineStatus.OK
        return self._status

    def counters(self) -> DeadlineCounters:
        """Return the counters since the last reset."""
        ratio = self._window_misses / self._filled if self._filled else 0.0
        return DeadlineCounters(
            self._periods,
            self._on_time,
            self._late,
            self._missing,
            self._streak,
            self._longest_streak,
            ratio,
        )

    def reset(self) -> None:
        """Clear the counters, the latency samples and a latched FAULT."""
        self._reset_counters()
        self.latency.clear()


class StreakCountingMonitor(DeadlineMonitor):
    """A DeadlineMonitor that also counts miss streaks by length (timing report only).

    The rules and the status are DeadlineMonitor's; the counts tell how often a streak
    longer than `streak_limit` began (by default the monitor's own max_consecutive_misses:
    how often the loop would have faulted had each fault been cleared at once), and when
    the first one began.
    """

    #: Upper bounds of the streak-length bins: 1, 2-5, 6-20, 21-100, longer.
    BINS = (1, 5, 20, 100)

    def __init__(
        self,
        period_s: float,
        max_consecutive_misses: int,
        max_miss_ratio: float,
        window: int,
        *,
        deadline_s: float | None = None,
        latency_capacity: int | None = None,
        streak_limit: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """As DeadlineMonitor, with the streak counts.

        `streak_limit` 0 means max_consecutive_misses; `clock` stamps the first fault-long
        streak (monotonic seconds).
        """
        super().__init__(
            period_s,
            max_consecutive_misses,
            max_miss_ratio,
            window,
            deadline_s=deadline_s,
            latency_capacity=latency_capacity,
        )
        if isinstance(streak_limit, bool) or not isinstance(streak_limit, int) or streak_limit < 0:
            raise ConfigError(f"streak_limit must be a non-negative integer, got {streak_limit!r}")
        self.streak_limit = streak_limit or max_consecutive_misses
        self._clock = clock
        self._reset_streaks()

    def _reset_streaks(self) -> None:
        self.streak_bins = [0] * (len(self.BINS) + 1)
        self.fault_streaks = 0
        self.first_fault_streak_at: float | None = None  # self._clock()
        self._run = 0

    def record(self, latency_s: float | None) -> DeadlineStatus:
        """As DeadlineMonitor.record, counting the streak that ends or grows."""
        status = super().record(latency_s)
        run = self._streak  # the base class's current streak (no allocation per period)
        if run == self.streak_limit + 1:
            self.fault_streaks += 1
            if self.first_fault_streak_at is None:
                self.first_fault_streak_at = self._clock()
        if run == 0 and self._run > 0:
            index = next((i for i, b in enumerate(self.BINS) if self._run <= b), len(self.BINS))
            self.streak_bins[index] += 1
        self._run = run
        return status

    def streaks(self) -> dict[str, int]:
        """Finished (and the ongoing) miss streaks by length, and how many were too long."""
        bins = list(self.streak_bins)
        if self._run > 0:
            index = next((i for i, b in enumerate(self.BINS) if self._run <= b), len(self.BINS))
            bins[index] += 1
        labels = ("1", "2-5", "6-20", "21-100", ">100")
        return {
            "fault_long": self.fault_streaks,
            "limit": self.streak_limit,
            **{f"len_{k}": v for k, v in zip(labels, bins, strict=True)},
        }

    def reset(self) -> None:
        """As DeadlineMonitor.reset, with the streak counts."""
        super().reset()
        self._reset_streaks()


class LockstepClock:
    """Simulated time in integer nanoseconds, so 1 ms steps never accumulate drift.

    Independent of rclpy: :meth:`sec_nanosec` gives the ``(sec, nanosec)`` pair of a
    ``builtin_interfaces/Time`` for the node to fill in.
    """

    def __init__(self, period_ns: int, start_ns: int = 0) -> None:
        """Create a clock at ``start_ns``.

        Args:
            period_ns: Step of :meth:`tick` (ns), positive.
            start_ns: Initial time (ns), non-negative.

        Raises:
            ConfigError: If a value is not an integer in range.
        """
        for name, value, minimum in (("period_ns", period_ns, 1), ("start_ns", start_ns, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
        self._period_ns = period_ns
        self._start_ns = start_ns
        self._now_ns = start_ns

    @classmethod
    def from_period_s(cls, period_s: float, start_ns: int = 0) -> LockstepClock:
        """Build a clock whose period is ``period_s`` rounded to whole nanoseconds.

        Raises:
            ConfigError: If the period is not positive or not a whole number of ns.
        """
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ConfigError(f"period_s must be positive and finite, got {period_s}")
        period_ns = round(period_s * NS_PER_S)
        if period_ns < 1 or abs(period_s * NS_PER_S - period_ns) > 1e-3:
            raise ConfigError(f"period_s must be a whole number of nanoseconds, got {period_s}")
        return cls(period_ns, start_ns)

    @property
    def period_ns(self) -> int:
        """Step of tick() (ns)."""
        return self._period_ns

    @property
    def now_ns(self) -> int:
        """Current time (ns)."""
        return self._now_ns

    @property
    def now_s(self) -> float:
        """Current time (s); derived from the integer, so it does not drift."""
        return self._now_ns / NS_PER_S

    def tick(self) -> int:
        """Advance one period and return the new time (ns)."""
        self._now_ns += self._period_ns
        return self._now_ns

    def sec_nanosec(self) -> tuple[int, int]:
        """Return the current time as ``(sec, nanosec)``, nanosec in [0, 1e9)."""
        return split_ns(self._now_ns)

    def reset(self, start_ns: int | None = None) -> None:
        """Go back to ``start_ns`` (the construction time if None)."""
        if start_ns is not None:
            if isinstance(start_ns, bool) or not isinstance(start_ns, int) or start_ns < 0:
                raise ConfigError(f"start_ns must be an integer >= 0, got {start_ns!r}")
            self._start_ns = start_ns
        self._now_ns = self._start_ns


def split_ns(t_ns: int) -> tuple[int, int]:
    """Split a time in nanoseconds into ``(sec, nanosec)`` with nanosec in [0, 1e9).

    Raises:
        TimingError: If the time is negative (a ROS Time cannot hold it).
    """
    if t_ns < 0:
        raise TimingError(f"time must be non-negative, got {t_ns} ns")
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return sec, nanosec
