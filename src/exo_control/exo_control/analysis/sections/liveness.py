"""Liveness of the nodes that report on ``/diagnostics``: did each keep reporting?

Rules (the thresholds are those of `MetricsConfig`), per status name, on its stamps:

* **Clock.** A joint driver's and the controller's stamps are on the joint states' clock
  (simulated time in lockstep, wall time in real time), but a node with no joint state
  yet stamps with its own clock (wall time: in lockstep, decades away from the simulated
  stamps; the bag reader also puts the receive time in place of a zero stamp). Stamps
  outside a `ClockWindow` around the joint states are *off the clock*: they are counted,
  and left out.
* **Period.** In lockstep the periodic status (1 s of wall time) lasts in simulated time
  whatever the pace of the run made it, so the rule counts in the node's median observed
  period (of the positive steps between its stamps), never in seconds.
* A node is **alive to the end** when the last joint state is at most ``alive_periods``
  median periods after its last status. A **silent gap** is a gap between two statuses,
  or from the last one to the end, longer than ``silent_gap_periods`` median periods. A
  node **stayed alive** (`Liveness.ALIVE`) when it is alive to the end with no silent gap.
* Fewer than ``min_liveness_samples`` statuses, or stamps that never advance, leave the
  liveness **unknown**: neither alive nor silent.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import FloatArray, finite
from exo_control.analysis.series import DiagnosticSample
from exo_core import interfaces


class Liveness(Enum):
    """What the statuses of one node say about it."""

    ALIVE = "alive"
    """Alive to the end of the recording, with no silent gap."""
    SILENT = "silent"
    """Stopped before the end, or silent for a while (a silent gap)."""
    UNKNOWN = "unknown"
    """Too few statuses, or stamps that never advance, to tell."""


class ClockWindow(NamedTuple):
    """Stamps in [lo_ns, hi_ns] are on the joint states' clock."""

    lo_ns: float
    hi_ns: float

    def holds(self, stamp_ns: int) -> bool:
        """Whether `stamp_ns` is on the joint states' clock."""
        return self.lo_ns <= stamp_ns <= self.hi_ns


#: The window that keeps every stamp.
ANY_CLOCK = ClockWindow(float("-inf"), float("inf"))


@dataclass(frozen=True)
class StatusGap:
    """A stretch of time without a status of one node.

    Attributes:
        start_s: The status before the gap.
        end_s: The status after it, or the end of the recording.
        duration_s: Length of the gap.
        to_end: The gap lasts to the end of the recording.
    """

    start_s: float | None
    end_s: float | None
    duration_s: float | None
    to_end: bool


@dataclass(frozen=True)
class NodeLiveness:
    """Whether one status name kept reporting until the end of the recording.

    Attributes:
        role: The ``role`` KeyValue of its statuses (empty without one).
        samples: Its statuses on the joint states' clock.
        first_s: Its first status.
        last_s: Its last status.
        median_period_s: Median positive step between its stamps (None without one).
        largest_gap: Its longest silence, the one from its last status to the end included.
        silent_gaps: Its silences longer than ``silent_gap_periods`` median periods.
        alive_to_end: The end is within ``alive_periods`` median periods of its last
            status (None when its liveness is unknown).
        liveness: The verdict on this node.
        note: Why the liveness is unknown, or what made it silent (empty when alive).
    """

    role: str
    samples: int
    first_s: float | None
    last_s: float | None
    median_period_s: float | None
    largest_gap: StatusGap | None
    silent_gaps: list[StatusGap]
    alive_to_end: bool | None
    liveness: Liveness
    note: str


def _plural(n: int, word: str, suffix: str = "s") -> str:
    return f"{n} {word}{suffix if n != 1 else ''}"


def node_liveness(t_s: FloatArray, end_s: float, role: str, cfg: MetricsConfig) -> NodeLiveness:
    """Liveness of one status name from its status times.

    Args:
        t_s: Sorted times of its statuses (on the joint states' clock).
        end_s: End of the recording (the last joint state).
        role: The ``role`` of its statuses.
        cfg: ``alive_periods``, ``silent_gap_periods`` and ``min_liveness_samples``.

    Returns:
        The figures and the verdict (see the module docstring).
    """
    times: list[float] = t_s.tolist()
    n = len(times)
    if n == 0:
        note = "no status on the joint states' clock"
        return NodeLiveness(role, 0, None, None, None, None, [], None, Liveness.UNKNOWN, note)
    steps = np.diff(t_s)
    positive = steps[steps > 0]
    period = float(np.median(positive)) if positive.size else None
    gaps = [StatusGap(a, b, finite(b - a), False) for a, b in itertools.pairwise(times)]
    tail = end_s - times[-1]
    if tail > 0:
        gaps.append(StatusGap(times[-1], end_s, finite(tail), True))
    largest = max(gaps, key=lambda g: g.duration_s or 0.0) if gaps else None
    first, last = finite(times[0]), finite(times[-1])
    if n < cfg.min_liveness_samples or period is None:
        note = (
            f"{_plural(n, 'status', 'es')}, fewer than {cfg.min_liveness_samples}"
            if n < cfg.min_liveness_samples
            else "its stamps never advance"
        )
        return NodeLiveness(role, n, first, last, period, largest, [], None, Liveness.UNKNOWN, note)
    silent = [g for g in gaps if (g.duration_s or 0.0) > cfg.silent_gap_periods * period]
    alive = tail <= cfg.alive_periods * period
    notes = [] if alive else [f"stopped at {times[-1]:.3f} s, {tail:.3g} s before the end"]
    inner = [(g.duration_s or 0.0, g.start_s or 0.0) for g in silent if not g.to_end]
    if inner:
        length, start = max(inner)
        notes.append(
            f"{_plural(len(inner), 'silent gap')}, longest {length:.3g} s at {start:.3f} s"
        )
    liveness = Liveness.ALIVE if alive and not silent else Liveness.SILENT
    return NodeLiveness(
        role, n, first, last, period, largest, silent, alive, liveness, "; ".join(notes)
    )


def status_liveness(
    samples: Sequence[DiagnosticSample],
    t0_ns: int,
    end_ns: int,
    cfg: MetricsConfig,
    clock: ClockWindow = ANY_CLOCK,
) -> tuple[dict[str, NodeLiveness], int]:
    """Liveness of every status name.

    Args:
        samples: Status entries, in any order.
        t0_ns: Time origin.
        end_ns: End of the recording (the last joint state).
        cfg: Thresholds.
        clock: Stamps outside it are off the joint states' clock, and left out.

    Returns:
        Status name to its liveness (in order of first status), and the number of
        statuses left out.
    """
    stamps: dict[str, list[int]] = {}
    roles: dict[str, str] = {}
    off_clock = 0
    for s in sorted(samples, key=lambda x: x.stamp_ns):
        times = stamps.setdefault(s.name, [])
        role = s.value(interfaces.DIAG_ROLE)
        if role:
            roles[s.name] = role
        if clock.holds(s.stamp_ns):
            times.append(s.stamp_ns)
        else:
            off_clock += 1
    end_s = (end_ns - t0_ns) * 1e-9
    nodes = {
        name: node_liveness(
            np.asarray(np.asarray(times, dtype=np.int64) - t0_ns, dtype=np.float64) * 1e-9,
            end_s,
            roles.get(name, ""),
            cfg,
        )
        for name, times in stamps.items()
    }
    return nodes, off_clock


def liveness_rule(cfg: MetricsConfig) -> str:
    """The liveness rule, as the report states it."""
    return (
        f"alive to the end: last status at most {cfg.alive_periods:g} median periods "
        f"before the last joint state; silent gap: longer than {cfg.silent_gap_periods:g} "
        f"median periods; unknown with fewer than {cfg.min_liveness_samples} statuses "
        "(periods from the stamps: simulated time in lockstep)"
    )
