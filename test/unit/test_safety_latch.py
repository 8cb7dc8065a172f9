"""The driver's fault latch: the first fault stands, clear says what it removed, threads."""

from __future__ import annotations

import threading

from exo_core.safety.latch import HISTORY, FaultCode, FaultLatch


def test_first_fault_latches_and_later_trips_do_not_replace_it() -> None:
    latch = FaultLatch()
    assert not latch.active and latch.fault is None
    assert latch.trip(FaultCode.DEADLINE_STREAK, "missed 40", 1.0)
    assert not latch.trip(FaultCode.LOOP_DIED, "raised", 2.0)
    fault = latch.fault
    assert fault is not None and latch.active
    assert (fault.code, fault.reason, fault.at_s) == (FaultCode.DEADLINE_STREAK, "missed 40", 1.0)
    assert [f.code for f in latch.history()] == [FaultCode.DEADLINE_STREAK, FaultCode.LOOP_DIED]


def test_clear_returns_the_latched_fault_and_allows_a_new_one() -> None:
    latch = FaultLatch()
    assert latch.clear() is None
    latch.trip(FaultCode.INTEGRATION, "nan", 0.5)
    cleared = latch.clear()
    assert cleared is not None and cleared.code is FaultCode.INTEGRATION
    assert not latch.active
    assert latch.trip(FaultCode.LOOP_NEVER_CLOSED, "never", 3.0)
    assert latch.fault is not None and latch.fault.code is FaultCode.LOOP_NEVER_CLOSED


def test_history_is_bounded() -> None:
    latch = FaultLatch()
    for i in range(HISTORY + 10):
        latch.trip(FaultCode.DEADLINE_STREAK, str(i), float(i))
    history = latch.history()
    assert len(history) == HISTORY
    assert history[-1].reason == str(HISTORY + 9)
    assert latch.fault is not None and latch.fault.reason == "0"  # the latched one stays


def test_exactly_one_of_many_racing_trips_latches() -> None:
    latch = FaultLatch()
    start = threading.Barrier(8)
    won: list[bool] = []

    def trip(i: int) -> None:
        start.wait()
        won.append(latch.trip(FaultCode.DEADLINE_STREAK, str(i), 0.0))

    threads = [threading.Thread(target=trip, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert won.count(True) == 1


def test_codes_are_distinct_strings() -> None:
    values = [c.value for c in FaultCode]
    assert len(set(values)) == len(values)
    assert all(v and v == v.strip() and " " not in v for v in values)
