"""Unit tests of exo_core.safety.timing: deadline monitor, latency percentiles, lockstep clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_core.errors import ConfigError, TimingError
from exo_core.safety.timing import (
    DeadlineMonitor,
    DeadlineStatus,
    LatencyStats,
    LockstepClock,
    split_ns,
)

PERIOD_S = 1e-3
ON_TIME_S = 0.3e-3


def make_monitor(max_streak: int = 3, max_ratio: float = 0.5, window: int = 10) -> DeadlineMonitor:
    return DeadlineMonitor(PERIOD_S, max_streak, max_ratio, window)


# --- DeadlineMonitor ---------------------------------------------------------------------


def test_fault_after_a_streak_beyond_the_limit_and_latched() -> None:
    monitor = make_monitor(max_streak=3, max_ratio=1.0)
    assert monitor.record(ON_TIME_S) is DeadlineStatus.OK
    # Three misses are tolerated (DEGRADED), the fourth in a row is a safety fault.
    assert monitor.record(None) is DeadlineStatus.DEGRADED
    assert monitor.record(1.5e-3) is DeadlineStatus.DEGRADED
    assert monitor.record(None) is DeadlineStatus.DEGRADED
    assert monitor.record(None) is DeadlineStatus.FAULT
    # Latched: on-time commands do not clear a safety fault.
    for _ in range(20):
        assert monitor.record(ON_TIME_S) is DeadlineStatus.FAULT
    counters = monitor.counters()
    assert counters.longest_streak == 4
    assert counters.consecutive_misses == 0
    monitor.reset()
    assert monitor.status is DeadlineStatus.OK
    assert monitor.counters().periods == 0
    assert monitor.latency.count == 0
    assert monitor.record(ON_TIME_S) is DeadlineStatus.OK


def test_ok_when_misses_stay_isolated() -> None:
    monitor = make_monitor(max_streak=2, max_ratio=0.5, window=10)
    statuses = []
    for k in range(200):
        # One miss every third period: streak 1 <= 2, ratio about 1/3 <= 0.5.
        statuses.append(monitor.record(None if k % 3 == 2 else ON_TIME_S))
    assert DeadlineStatus.FAULT not in statuses
    assert all(
        s is (DeadlineStatus.DEGRADED if k % 3 == 2 else DeadlineStatus.OK)
        for k, s in enumerate(statuses)
    )


def test_all_on_time_is_ok() -> None:
    monitor = make_monitor(max_streak=0, max_ratio=0.0)
    assert all(monitor.record(ON_TIME_S) is DeadlineStatus.OK for _ in range(100))
    counters = monitor.counters()
    assert (counters.periods, counters.on_time, counters.late, counters.missing) == (100, 100, 0, 0)


def test_zero_tolerated_streak_makes_any_miss_a_fault() -> None:
    monitor = make_monitor(max_streak=0, max_ratio=1.0)
    assert monitor.record(ON_TIME_S) is DeadlineStatus.OK
    assert monitor.record(None) is DeadlineStatus.FAULT


def test_windowed_miss_ratio_degrades_until_misses_leave_the_window() -> None:
    monitor = make_monitor(max_streak=5, max_ratio=0.1, window=10)
    for _ in range(10):
        monitor.record(ON_TIME_S)
    monitor.record(None)
    assert monitor.record(ON_TIME_S) is DeadlineStatus.OK  # 1/10 is within 0.1
    monitor.record(None)
    assert monitor.record(ON_TIME_S) is DeadlineStatus.DEGRADED  # 2/10 > 0.1
    assert monitor.counters().window_miss_ratio == pytest.approx(0.2)
    statuses = [monitor.record(ON_TIME_S) for _ in range(10)]
    assert statuses[-1] is DeadlineStatus.OK
    assert monitor.counters().window_miss_ratio == 0.0


def test_classification_of_latencies_and_counters() -> None:
    monitor = DeadlineMonitor(PERIOD_S, 100, 1.0, 50, deadline_s=0.5e-3)
    for latency_s in (0.0, 0.49e-3, 0.5e-3, 0.9e-3, 1.0e-3, 3e-3, None, None):
        monitor.record(latency_s)
    counters = monitor.counters()
    assert counters.periods == 8
    assert counters.on_time == 2  # strictly below the deadline
    assert counters.late == 4  # at or beyond it (a full period is late)
    assert counters.missing == 2
    assert counters.periods == counters.on_time + counters.late + counters.missing
    assert counters.consecutive_misses == 6
    assert monitor.latency.count == 6  # missing periods carry no latency
    summary = monitor.latency.summary()
    assert summary is not None and summary.max_s == 3e-3


def test_default_deadline_is_the_period() -> None:
    monitor = make_monitor()
    assert monitor.deadline_s == PERIOD_S
    monitor.record(0.999e-3)
    monitor.record(1e-3)
    counters = monitor.counters()
    assert (counters.on_time, counters.late) == (1, 1)


@pytest.mark.parametrize("latency_s", [-1e-6, math.nan, math.inf])
def test_malformed_latency_raises(latency_s: float) -> None:
    monitor = make_monitor()
    with pytest.raises(TimingError):
        monitor.record(latency_s)


@pytest.mark.parametrize(
    ("args", "kwargs", "message"),
    [
        ((0.0, 3, 0.5, 10), {}, "period_s"),
        ((PERIOD_S, -1, 0.5, 10), {}, "max_consecutive_misses"),
        ((PERIOD_S, 3, 1.5, 10), {}, "max_miss_ratio"),
        ((PERIOD_S, 3, 0.5, 0), {}, "window"),
        ((PERIOD_S, 3, 0.5, 10), {"deadline_s": -2e-3}, "deadline_s"),
        ((PERIOD_S, 3, 0.5, 10), {"deadline_s": math.inf}, "deadline_s"),
        ((PERIOD_S, 3, 0.5, 10), {"latency_capacity": 0}, "capacity"),
    ],
)
def test_monitor_config_validation(
    args: tuple[float, int, float, int], kwargs: dict[str, float], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        DeadlineMonitor(*args, **kwargs)  # type: ignore[arg-type]


# --- LatencyStats ------------------------------------------------------------------------


def test_latency_percentiles_match_numpy_over_the_ring() -> None:
    rng = np.random.default_rng(7)
    samples_s = rng.lognormal(mean=math.log(0.3e-3), sigma=0.6, size=5000)
    stats = LatencyStats(capacity=2000)
    assert stats.summary() is None
    for x in samples_s[:500]:
        stats.add(float(x))
    partial = stats.summary()
    assert partial is not None and partial.n_samples == 500
    np.testing.assert_allclose(
        (partial.p50_s, partial.p99_s, partial.p999_s),
        np.percentile(samples_s[:500], (50.0, 99.0, 99.9)),
        rtol=1e-12,
    )
    for x in samples_s[500:]:
        stats.add(float(x))
    window = samples_s[-2000:]  # the ring wrapped: only the last `capacity` samples count
    summary = stats.summary()
    assert summary is not None and summary.n_samples == 2000
    np.testing.assert_allclose(
        (summary.p50_s, summary.p99_s, summary.p999_s, summary.max_s),
        (*np.percentile(window, (50.0, 99.0, 99.9)), window.max()),
        rtol=1e-12,
    )
    np.testing.assert_array_equal(stats.samples_s(), window)  # oldest first
    stats.clear()
    assert stats.count == 0 and stats.summary() is None


def test_latency_stats_rejects_bad_samples() -> None:
    stats = LatencyStats(4)
    with pytest.raises(TimingError):
        stats.add(-1.0)
    with pytest.raises(ConfigError):
        LatencyStats(0)


# --- LockstepClock -----------------------------------------------------------------------


def test_lockstep_clock_does_not_drift() -> None:
    clock = LockstepClock.from_period_s(1e-3)
    assert clock.period_ns == 1_000_000
    t_float_s = 0.0
    for _ in range(100_000):
        clock.tick()
        t_float_s += 1e-3
    assert clock.now_ns == 100 * 1_000_000_000
    assert clock.sec_nanosec() == (100, 0)
    assert clock.now_s == 100.0
    assert t_float_s != 100.0  # what the integer clock avoids


def test_lockstep_clock_sec_nanosec_and_reset() -> None:
    clock = LockstepClock(1_000_000, start_ns=1_999_000_000)
    clock.tick()
    assert clock.sec_nanosec() == (2, 0)
    clock.tick()
    assert clock.sec_nanosec() == (2, 1_000_000)
    clock.reset()
    assert clock.now_ns == 1_999_000_000
    clock.reset(start_ns=0)
    assert clock.now_ns == 0
    assert split_ns(1_500_000_000) == (1, 500_000_000)
    with pytest.raises(TimingError):
        split_ns(-1)


@pytest.mark.parametrize("period_s", [0.0, -1e-3, math.nan, 1.5e-10, 1.0000001e-3])
def test_lockstep_clock_rejects_bad_periods(period_s: float) -> None:
    with pytest.raises(ConfigError):
        LockstepClock.from_period_s(period_s)


def test_latency_summary_of_the_most_recent_samples() -> None:
    import numpy as np

    from exo_core.safety.timing import LatencyStats

    rng = np.random.default_rng(7)
    samples = rng.exponential(1e-3, size=2500)
    stats = LatencyStats(1000)
    for x in samples:
        stats.add(float(x))
    for last in (1, 10, 999, 1000, 5000):
        kept = samples[-min(last, 1000) :]
        got = stats.summary(last=last)
        assert got is not None and got.n_samples == kept.size
        assert got.p50_s == np.percentile(kept, 50.0)
        assert got.p99_s == np.percentile(kept, 99.0)
        assert got.max_s == kept.max()
