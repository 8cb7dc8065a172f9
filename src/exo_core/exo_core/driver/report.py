"""The driver's timing report: what the setpoint-age monitor saw, and the loop's schedule.

ROS-free, with an injected monotonic clock. Besides the monitor's figures (the age of
the setpoint in force at each period once armed), the report keeps the state-to-command
latency of the first answer to every state, the age of every setpoint used, how late
each period started against its schedule and the periods skipped after a stall, the
achieved publication intervals (real time), and the faults of the window. The window
starts at creation and again on `reset` (the driver resets it with the monitor, on
clear_fault), so its figures and the monitor's agree.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from exo_core.safety.latch import Fault
from exo_core.safety.timing import LatencyStats, LatencySummary, StreakCountingMonitor

#: Latency bound under which the loop is safe with the paper's gains (docs/PAPERS.md), s;
#: the report gives the share of periods answered within it beside the deadline's.
SAFE_LATENCY_S = 0.0005


@dataclass(frozen=True)
class ReportCounters:
    """The driver's own counters the report shows next to the monitor's."""

    steps: int
    """Periods integrated (applied) since the driver started."""
    zero_torque_periods: int
    """Periods applied with zero torque since the driver started."""
    rejected_commands: int
    """Commands refused by validation since the driver started."""


class TimingReport:
    """Latency and interval samples of the report's window, and its faults."""

    def __init__(self, capacity: int, clock: Callable[[], float]) -> None:
        """An empty window starting now, `capacity` samples per series.

        Raises:
            ConfigError: If capacity is not a positive integer.
        """
        self._clock = clock
        self.arrivals = LatencyStats(capacity)
        """First answer to each state published, however late (s)."""
        self.intervals = LatencyStats(capacity)
        """Intervals between publications (real time only), s."""
        self.ages = LatencyStats(capacity)
        """Age of the setpoint at each use (real time), s."""
        self.lateness = LatencyStats(capacity)
        """How late each period started against its schedule (real time), s."""
        self.skipped_periods = 0
        self.faults: list[dict[str, object]] = []
        self._last_answered_ns = -1
        self._last_pub = 0.0
        self._started = clock()
        self._t0 = self._started
        self._steps0 = 0
        self._zero0 = 0

    def reset(self, counters: ReportCounters) -> None:
        """Start a new window now, counting from `counters`."""
        self._t0 = self._clock()
        self._steps0 = counters.steps
        self._zero0 = counters.zero_torque_periods
        self.arrivals.clear()
        self.intervals.clear()
        self.ages.clear()
        self.lateness.clear()
        self.skipped_periods = 0
        self.faults.clear()

    def answered(self, state_ns: int, latency_s: float) -> None:
        """A command answering `state_ns` arrived `latency_s` after its publication.

        Only the first answer to each state counts.
        """
        if state_ns != self._last_answered_ns:
            self._last_answered_ns = state_ns
            self.arrivals.add(max(latency_s, 0.0))

    def published(self, t_s: float) -> None:
        """A state was published at `t_s` (real time: the achieved period)."""
        if self._last_pub > 0.0:
            self.intervals.add(t_s - self._last_pub)
        self._last_pub = t_s

    def setpoint_used(self, age_s: float) -> None:
        """A setpoint `age_s` old was used (or judged) this period."""
        self.ages.add(max(age_s, 0.0))

    def period_started(self, lateness_s: float) -> None:
        """A period started `lateness_s` after its schedule."""
        self.lateness.add(max(lateness_s, 0.0))

    def skipped(self, periods: int) -> None:
        """The loop gave up `periods` periods to catch up after a stall."""
        self.skipped_periods += max(periods, 0)

    def fault(self, fault: Fault, period: int) -> None:
        """A fault latched in the window, at monitor period `period`."""
        self.faults.append(
            {
                "after_s": round(fault.at_s - self._t0, 3),
                "period": period,
                "code": fault.code.value,
                "reason": fault.reason,
            }
        )

    def window_s(self) -> float:
        """Length of the window so far (s)."""
        return self._clock() - self._t0

    def rate_hz(self, counters: ReportCounters) -> float:
        """Periods applied per second of the window."""
        elapsed = self.window_s()
        return (counters.steps - self._steps0) / elapsed if elapsed > 0 else 0.0

    def summary(
        self,
        monitor: StreakCountingMonitor,
        fault: Fault | None,
        counters: ReportCounters,
        *,
        lockstep: bool,
        max_consecutive_misses: int,
    ) -> dict[str, object]:
        """The window's figures as plain JSON types (docs/LOOP_TIMING.md reads them)."""
        c = monitor.counters()
        period_s = monitor.period_s
        in_period = monitor.latency
        samples = in_period.samples_s()
        periods = c.periods
        steps = counters.steps - self._steps0
        return {
            "mode": "lockstep" if lockstep else "realtime",
            "period_s": period_s,
            "deadline_s": monitor.deadline_s,
            "safe_latency_s": SAFE_LATENCY_S,
            "window_s": self.window_s(),
            "uptime_s": self._clock() - self._started,
            "steps": steps,
            "loop_rate_hz": self.rate_hz(counters),
            "periods": periods,
            "on_time": c.on_time,
            "late": c.late,
            "missing": c.missing,
            "on_time_share": c.on_time / periods if periods else None,
            "within_safe_latency_share": (
                int(np.count_nonzero(samples < SAFE_LATENCY_S)) / periods if periods else None
            ),
            "longest_miss_streak": c.longest_streak,
            "consecutive_misses": c.consecutive_misses,
            # How often a fault-long streak (> report_streak_limit, by default
            # max_consecutive_misses) began: the faults the loop would have latched had
            # each been cleared at once.
            "miss_streaks": monitor.streaks(),
            "first_fault_long_after_s": (
                None
                if monitor.first_fault_streak_at is None
                else monitor.first_fault_streak_at - self._t0
            ),
            "max_consecutive_misses": max_consecutive_misses,
            "monitor_armed": periods > 0,
            "window_miss_ratio": c.window_miss_ratio,
            "status": monitor.status.value,
            "fault_code": fault.code.value if fault else "",
            "fault_reason": fault.reason if fault else "",
            "faults": list(self.faults),
            "zero_torque_periods": counters.zero_torque_periods - self._zero0,
            "rejected_commands": counters.rejected_commands,
            "latency_capacity": in_period.capacity,
            "latency_truncated": c.on_time + c.late > in_period.count,
            # Commands answered before the next period (what the monitor counts).
            "latency_in_period": summary_ms(in_period.summary()),
            # First answer to each state however late (the tail the monitor cannot see).
            "latency_all_answers": summary_ms(self.arrivals.summary()),
            "answers": self.arrivals.count,
            # Independent of the monitor's arming: first answers within the deadline (and
            # within SAFE_LATENCY_S) per state published in the window.
            "answered_within_deadline_share": share_below(self.arrivals, monitor.deadline_s, steps),
            "answered_within_safe_share": share_below(self.arrivals, SAFE_LATENCY_S, steps),
            "publish_interval": summary_ms(self.intervals.summary()),
            # Real time: the age of the setpoint at each use, and the loop's own schedule.
            "setpoint_age": summary_ms(self.ages.summary()),
            "period_start_lateness": summary_ms(self.lateness.summary()),
            "started_within_0_1ms_share": share_below(self.lateness, 1e-4, self.lateness.count),
            "started_within_0_2ms_share": share_below(self.lateness, 2e-4, self.lateness.count),
            "skipped_periods": self.skipped_periods,
            "overruns_1_5_period": int(
                np.count_nonzero(self.intervals.samples_s() > 1.5 * period_s)
            ),
        }


def summary_ms(summary: LatencySummary | None) -> dict[str, float | int] | None:
    """A LatencySummary in ms for the JSON report."""
    if summary is None:
        return None
    return {
        "n": summary.n_samples,
        "p50_ms": summary.p50_s * 1e3,
        "p99_ms": summary.p99_s * 1e3,
        "p999_ms": summary.p999_s * 1e3,
        "max_ms": summary.max_s * 1e3,
    }


def share_below(stats: LatencyStats, bound_s: float, total: int) -> float | None:
    """Share of `total` that the samples below `bound_s` make (None if total is 0)."""
    if total <= 0:
        return None
    return int(np.count_nonzero(stats.samples_s() < bound_s)) / total
