"""Real-time thread placement and period sleeping for driver loops (ROS-free, Linux).

CPU affinity and SCHED_FIFO are applied per kernel thread when the process is permitted
(CAP_SYS_NICE or an rtprio limit); what cannot be applied is returned as text, never
raised, so a driver runs unpinned on a machine that refuses. `sleep_until` sleeps to
within about 0.15 ms of the target and spins the rest (time.sleep alone overshoots by
up to a scheduler tick).
"""

from __future__ import annotations

import os
import threading
import time

#: Highest SCHED_FIFO priority the placement accepts (Linux allows 1..99; 99 is left to
#: the kernel's own threads).
MAX_RT_PRIORITY = 98


def parse_cpu_list(text: str) -> set[int]:
    """A taskset-style CPU list ('0', '0-1', '0,2-3'); empty for ''.

    Raises:
        ValueError: On a malformed list.
    """
    cpus: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(f"bad CPU list {text!r} (expected e.g. '0', '0-1', '0,2')") from None
        if first < 0 or last < first:
            raise ValueError(f"bad CPU range {part!r} in {text!r}")
        cpus.update(range(first, last + 1))
    return cpus


def thread_ids() -> list[int]:
    """Kernel thread ids of this process (Linux /proc; just this thread elsewhere)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [threading.get_native_id()]


def set_thread_placement(tid: int, cpus: set[int], rt_priority: int) -> list[str]:
    """Pin one thread to `cpus` (if any) and make it SCHED_FIFO `rt_priority` (if > 0).

    Returns:
        What could not be applied (not permitted, CPU absent, no such thread), one line each.
    """
    errors = []
    if cpus:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError as exc:
            errors.append(f"thread {tid}: affinity {sorted(cpus)}: {exc.strerror}")
    if rt_priority > 0:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(rt_priority))
        except OSError as exc:
            errors.append(f"thread {tid}: SCHED_FIFO {rt_priority}: {exc.strerror}")
    return errors


def sleep_until(t_monotonic: float) -> None:
    """Sleep to within ~0.1 ms of the target, then spin the rest (sleep is coarse)."""
    remaining = t_monotonic - time.monotonic()
    if remaining > 2e-4:
        time.sleep(remaining - 1.5e-4)
    while time.monotonic() < t_monotonic:
        pass


def place_threads(
    loop_tid: int,
    cpus: set[int],
    rt_priority: int,
    loop_cpus: set[int],
    loop_rt_priority: int,
) -> dict[str, object]:
    """Place every thread of the process (empty CPUs or priority 0: leave as is).

    The loop thread `loop_tid` goes on `loop_cpus` at `loop_rt_priority`; the main thread
    (the node's executor) on `cpus` at `rt_priority`; every other thread (the middleware's,
    a math library's pool) on `cpus` at normal scheduling. Those threads are not ours to
    make real-time: one of Fast DDS's, at SCHED_FIFO, kept its CPU for 0.33 s while a new
    participant was discovered, and every thread placed there with it stood still
    (docs/LOOP_TIMING.md).

    Returns:
        The request and the `errors` list (one line per refusal), as plain JSON types.
    """
    errors: list[str] = []
    main_tid = threading.main_thread().native_id
    for tid in thread_ids():
        if tid == loop_tid:
            errors += set_thread_placement(tid, loop_cpus, loop_rt_priority)
        else:
            errors += set_thread_placement(tid, cpus, rt_priority if tid == main_tid else 0)
    return {
        "cpu_affinity": sorted(cpus),
        "rt_priority": rt_priority,
        "rt_priority_threads": "main (executor) thread only",
        "loop_cpu_affinity": sorted(loop_cpus),
        "loop_rt_priority": loop_rt_priority,
        "errors": errors,
    }


def summarize_errors(errors: list[str]) -> str:
    """One line for a list of placement errors.

    The same refusal usually hits every thread: each distinct one is named once, with the
    number of threads it hit.
    """
    kinds: dict[str, int] = {}
    for error in errors:
        what = error.split(": ", 1)[-1]
        kinds[what] = kinds.get(what, 0) + 1
    return "; ".join(f"{what} ({n} thread{'s' if n > 1 else ''})" for what, n in kinds.items())
