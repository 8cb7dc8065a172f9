"""Diagnostics section: what each ``/diagnostics`` status name reported over the run.

Counts are of status entries (one ``DiagnosticArray`` carries several). An event is a
change of level, or of message while the level is not OK, of one status name; a name's
first OK is no event, a return to OK is. Events are listed in time order, at most
``max_events`` of them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from exo_control.analysis.sections.common import finite
from exo_control.analysis.series import DiagnosticSample, ExoBagData
from exo_core.interfaces import DiagnosticLevel


@dataclass(frozen=True)
class DiagnosticEvent:
    """A change of level (or of message while not OK) of one diagnostic status."""

    t_s: float | None
    name: str
    level: str
    message: str


@dataclass(frozen=True)
class DiagnosticName:
    """What one diagnostic status name reported."""

    samples: int
    max_level: str
    warn_samples: int
    error_samples: int
    stale_samples: int
    first_warn_s: float | None
    first_error_s: float | None
    last_message: str


@dataclass(frozen=True)
class DiagnosticMetrics:
    """The ``diagnostics`` section: ``/diagnostics`` over time.

    Attributes:
        samples: Status entries of every name.
        warn_samples: Entries at level WARN.
        error_samples: Entries at level ERROR.
        stale_samples: Entries at level STALE.
        by_name: Status name to what it reported, in order of first appearance.
        events: The first level changes of every name, in time order.
        events_not_listed: Level changes left out of `events`.
    """

    samples: int
    warn_samples: int
    error_samples: int
    stale_samples: int
    by_name: dict[str, DiagnosticName]
    events: list[DiagnosticEvent]
    events_not_listed: int

    def to_dict(self) -> dict[str, Any]:
        """The ``diagnostics`` entry of ``metrics.json``."""
        return asdict(self)


def _level_name(level: int) -> str:
    known = DiagnosticLevel._value2member_map_
    return DiagnosticLevel(level).name if level in known else f"LEVEL_{level}"


def diagnostic_metrics(
    samples: Sequence[DiagnosticSample], t0_ns: int, max_events: int = 200
) -> DiagnosticMetrics:
    """Count WARN/ERROR/STALE samples per status name and list their changes.

    Args:
        samples: Status entries in time order.
        t0_ns: Time origin.
        max_events: Longest event list kept.

    Returns:
        The figures, with the number of events left out of the list.
    """
    by: dict[str, list[DiagnosticSample]] = {}
    for s in sorted(samples, key=lambda x: x.stamp_ns):
        by.setdefault(s.name, []).append(s)
    names: dict[str, DiagnosticName] = {}
    events: list[DiagnosticEvent] = []
    for name, items in by.items():
        levels = [s.level for s in items]
        warn = [s for s in items if s.level == DiagnosticLevel.WARN]
        err = [s for s in items if s.level == DiagnosticLevel.ERROR]
        names[name] = DiagnosticName(
            samples=len(items),
            max_level=_level_name(max(levels)),
            warn_samples=len(warn),
            error_samples=len(err),
            stale_samples=sum(1 for v in levels if v == DiagnosticLevel.STALE),
            first_warn_s=finite((warn[0].stamp_ns - t0_ns) * 1e-9) if warn else None,
            first_error_s=finite((err[0].stamp_ns - t0_ns) * 1e-9) if err else None,
            last_message=items[-1].message,
        )
        prev: tuple[int, str] | None = (DiagnosticLevel.OK, "")
        for s in items:
            key = (s.level, s.message if s.level != DiagnosticLevel.OK else "")
            if key != prev and (s.level != DiagnosticLevel.OK or (prev and prev[0] != 0)):
                events.append(
                    DiagnosticEvent(
                        finite((s.stamp_ns - t0_ns) * 1e-9), name, _level_name(s.level), s.message
                    )
                )
            prev = key
    events.sort(key=lambda e: e.t_s if e.t_s is not None else math.inf)
    all_levels = [s.level for s in samples]
    return DiagnosticMetrics(
        samples=len(samples),
        warn_samples=sum(1 for v in all_levels if v == DiagnosticLevel.WARN),
        error_samples=sum(1 for v in all_levels if v == DiagnosticLevel.ERROR),
        stale_samples=sum(1 for v in all_levels if v == DiagnosticLevel.STALE),
        by_name=names,
        events=events[:max_events],
        events_not_listed=max(0, len(events) - max_events),
    )


def diagnostics_section(data: ExoBagData, max_events: int = 200) -> DiagnosticMetrics | None:
    """Diagnostic figures of the bag, or None without ``/diagnostics``."""
    if data.diagnostics is None:
        return None
    return diagnostic_metrics(data.diagnostics.samples, data.t0_ns, max_events)
