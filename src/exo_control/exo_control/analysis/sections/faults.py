"""Faults section: supervisor modes over time and the spells of MODE_FAULT.

Each ``SupervisorState`` message's mode holds until the next message, and the last one
until the end of the recording (the last joint state); a fault spell still in FAULT at
the end is ``open``. The reason of a spell is the first non-empty ``fault_reason`` in
it. Mode names come from the message's ``MODE_*`` constants (`exo_core.interfaces.Mode`
when the bag does not say).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.sections.common import FloatArray, finite, true_runs
from exo_control.analysis.series import ExoBagData
from exo_core.interfaces import Mode


@dataclass(frozen=True)
class FaultPeriod:
    """A spell of MODE_FAULT."""

    start_s: float | None
    end_s: float | None
    duration_s: float | None
    reason: str
    open: bool


@dataclass(frozen=True)
class ModeChange:
    """A supervisor mode change."""

    t_s: float | None
    from_mode: str
    to_mode: str


@dataclass(frozen=True)
class FaultMetrics:
    """The ``faults`` section: supervisor modes over time and fault spells.

    Attributes:
        fault_count: Spells of MODE_FAULT.
        fault_time_s: Time spent in MODE_FAULT.
        fault_periods: The spells in time order.
        mode_time_s: Mode name to the time spent in it (every named mode, 0 if unused).
        mode_changes: Every change of mode, in time order.
    """

    fault_count: int
    fault_time_s: float | None
    fault_periods: list[FaultPeriod]
    mode_time_s: dict[str, float | None]
    mode_changes: list[ModeChange]

    def to_dict(self) -> dict[str, Any]:
        """The ``faults`` entry of ``metrics.json``."""
        return asdict(self)


def fault_metrics(
    t_s: FloatArray,
    mode: NDArray[np.uint8],
    fault_reason: Sequence[str],
    end_s: float,
    mode_names: Mapping[int, str] | None = None,
) -> FaultMetrics:
    """Fault spells and time per mode; each message's mode holds until the next.

    Args:
        t_s: Sorted supervisor message times (n,).
        mode: Mode per message.
        fault_reason: ``fault_reason`` per message.
        end_s: End of the recording (the last mode holds until then).
        mode_names: Value to name of the ``MODE_*`` constants (default `Mode`).

    Returns:
        The figures.
    """
    names = dict(mode_names) if mode_names else {m.value: m.name for m in Mode}

    def mode_name(value: int) -> str:
        return names.get(value, f"MODE_{value}")

    fault = next((v for v, n in names.items() if n == "FAULT"), int(Mode.FAULT))
    n = t_s.shape[0]
    if n == 0:
        return FaultMetrics(0, 0.0, [], {}, [])
    ends = np.append(t_s[1:], max(end_s, float(t_s[-1])))
    mode_time: dict[str, float | None] = dict.fromkeys(names.values(), 0.0)
    for m in np.unique(mode).tolist():
        mode_time[mode_name(m)] = finite(np.sum((ends - t_s)[mode == m]))
    change = np.concatenate(([False], np.diff(mode.astype(np.int16)) != 0))
    changes = [
        ModeChange(finite(t_s[i]), mode_name(int(mode[i - 1])), mode_name(int(mode[i])))
        for i in np.flatnonzero(change).tolist()
    ]
    starts, stops = true_runs(mode == fault)
    periods: list[FaultPeriod] = []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        is_open = b >= n
        t_end = float(ends[-1]) if is_open else float(t_s[b])
        reason = next((r for r in fault_reason[a:b] if r), "")
        periods.append(
            FaultPeriod(finite(t_s[a]), finite(t_end), finite(t_end - t_s[a]), reason, is_open)
        )
    total = sum(p.duration_s or 0.0 for p in periods)
    return FaultMetrics(len(periods), finite(total), periods, mode_time, changes)


def faults_section(data: ExoBagData, end_s: float) -> FaultMetrics | None:
    """Fault figures of the bag's ``/exo/supervisor_state``, sorted by stamp.

    Args:
        data: The bag.
        end_s: End of the recording (time of the last joint state).

    Returns:
        The section, or None without supervisor states.
    """
    sup = data.supervisor
    if sup is None:
        return None
    order = np.argsort(sup.stamp_ns, kind="stable")
    reasons = [sup.fault_reason[i] for i in order.tolist()]
    return fault_metrics(
        data.rel_s(sup.stamp_ns[order]), sup.mode[order], reasons, end_s, sup.mode_names
    )
