"""Safety section: latched faults, how fast the loop answered them, and node liveness.

The faults are those the loop's nodes report on ``/diagnostics``; the liveness of every
status name is `liveness.status_liveness`, whose rules (and the joint states' clock,
outside which a stamp is left out) are in its module. Rules (the thresholds are those of
`MetricsConfig`):

* **Latched fault.** One per status name and new ``fault_count``, at the first status at
  ERROR with that count (the at-once status a node publishes when it latches; the
  periodic ones repeat it, and a reset leaves the count as it is); a count below the one
  before is a restarted node, whose counts start over. Without a readable
  ``fault_count``, a status has a fault where it turns ERROR with a non-empty
  ``fault_code``, or changes that code while at ERROR. Statuses are taken in stamp
  order; a fault stamped off the joint states' clock is listed without a time or
  reaction times.
* **Zero torque** (joint-driver faults): from the fault's stamp to the first joint state
  stamped at or after it whose effort is zero (``zero_torque_tol_nm``) at every joint it
  carries.
* **Supervisor FAULT** (faults of the loop's roles, `exo_core.interfaces.LOOP_ROLES`):
  from the fault's stamp to the start of the first FAULT spell of
  ``/exo/supervisor_state`` that starts at or after the stamp less
  ``supervisor_fault_lead_s`` (so it may be negative by that much); none when the
  supervisor was already in a FAULT spell that began earlier, or when no spell starts
  before the recording ends.
* **Clock window** of a bag: the joint states' span widened by the bag's duration (at
  least 1 s) on each side, which holds every stamp of a real-time run and none of the
  wall-time stamps of a lockstep one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Final, NamedTuple

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import FloatArray, finite, true_runs
from exo_control.analysis.sections.liveness import (
    ANY_CLOCK,
    ClockWindow,
    Liveness,
    NodeLiveness,
    liveness_rule,
    status_liveness,
)
from exo_control.analysis.series import DiagnosticSample, ExoBagData
from exo_core import interfaces
from exo_core.interfaces import DiagnosticLevel

IntArray = NDArray[np.int64]

#: End of a FAULT spell still open when the recording ends.
OPEN_SPELL_END_NS: Final = int(np.iinfo(np.int64).max)


class FaultStatus(NamedTuple):
    """The status at which a node latched a fault."""

    stamp_ns: int
    name: str
    role: str
    code: str
    reason: str
    fault_count: int | None


class FaultSpells(NamedTuple):
    """The supervisor's FAULT spells: start and end stamps, `OPEN_SPELL_END_NS` if open."""

    start_ns: IntArray
    end_ns: IntArray


@dataclass(frozen=True)
class LatchedFault:
    """A fault one node latched, and how fast the loop answered it.

    Attributes:
        t_s: Stamp of the status that first reported it (None off the clock).
        node: Status name.
        role: The status's ``role`` KeyValue (empty without one).
        code: The status's ``fault_code`` (an `exo_core.safety.latch.FaultCode` value).
        reason: The status's message: the fault's reason.
        fault_count: The status's ``fault_count`` (None without one).
        zero_torque_ms: Joint-driver faults: the fault's stamp to the first joint state
            with zero torque at every joint (None for other roles, or if none follows).
        supervisor_fault_ms: Loop-node faults: the fault's stamp to the start of the
            supervisor's FAULT (None for other roles, without supervisor states, when
            it was already in FAULT, or when no FAULT follows).
        supervisor_already_in_fault: The supervisor was in FAULT since before the fault.
    """

    t_s: float | None
    node: str
    role: str
    code: str
    reason: str
    fault_count: int | None
    zero_torque_ms: float | None
    supervisor_fault_ms: float | None
    supervisor_already_in_fault: bool


@dataclass(frozen=True)
class SafetySection:
    """The ``safety`` section: latched faults, reaction times and node liveness.

    Attributes:
        verdict: One line: whether every node stayed alive, and the latched faults.
        every_node_alive: True when every node stayed alive, False when one did not,
            None when no node is silent but some (or all) are unknown.
        latched_faults: Number of faults in `faults`.
        faults: The latched faults, in time order.
        nodes: Status name to its liveness, in order of first status.
        off_clock_samples: Statuses stamped off the joint states' clock (left out).
        supervisor_states: The bag has supervisor states (reaction to FAULT measured).
        reaction_rule: How the reaction times are measured.
        liveness_rule: The liveness rule with its thresholds.
    """

    verdict: str
    every_node_alive: bool | None
    latched_faults: int
    faults: list[LatchedFault]
    nodes: dict[str, NodeLiveness]
    off_clock_samples: int
    supervisor_states: bool
    reaction_rule: str
    liveness_rule: str

    def to_dict(self) -> dict[str, Any]:
        """The ``safety`` entry of ``metrics.json``."""
        return asdict(self)


def _count(text: str | None) -> int | None:
    """A ``fault_count`` value as an integer, None if absent or unreadable."""
    if text is None:
        return None
    try:
        return int(text)
    except ValueError:
        return None


def latched_faults(samples: Sequence[DiagnosticSample]) -> list[FaultStatus]:
    """The faults the statuses report, one per status name and new ``fault_count``.

    Args:
        samples: Status entries, in any order (they are taken in stamp order).

    Returns:
        The status that first reported each fault, in stamp order.
    """
    by: dict[str, list[DiagnosticSample]] = {}
    for s in sorted(samples, key=lambda x: x.stamp_ns):
        by.setdefault(s.name, []).append(s)
    out: list[FaultStatus] = []
    for name, items in by.items():
        reported: set[int] = set()
        last_count: int | None = None
        prev_error, prev_code = False, ""
        for s in items:
            error = s.level == DiagnosticLevel.ERROR
            code = s.value(interfaces.DIAG_FAULT_CODE) or ""
            count = _count(s.value(interfaces.DIAG_FAULT_COUNT))
            if count is not None:
                if last_count is not None and count < last_count:
                    reported.clear()  # a restarted node counts from 0 again
                last_count = count
                new = error and count not in reported
                if new:
                    reported.add(count)
            else:
                new = error and bool(code) and (not prev_error or code != prev_code)
            if new:
                role = s.value(interfaces.DIAG_ROLE) or ""
                out.append(FaultStatus(s.stamp_ns, name, role, code, s.message, count))
            prev_error, prev_code = error, code
    out.sort(key=lambda f: f.stamp_ns)
    return out


def zero_torque_stamps(stamp_ns: IntArray, effort_nm: FloatArray, tol_nm: float) -> IntArray:
    """Sorted stamps of the joint states with zero torque at every joint they carry.

    Args:
        stamp_ns: Joint-state stamps (n,), in any order.
        effort_nm: Applied torque (n, joints), NaN where a state lacks the joint.
        tol_nm: Torques up to this magnitude are zero.

    Returns:
        The stamps of the states whose every present joint is within `tol_nm` of zero
        (a state with no effort at all is not one).
    """
    present = ~np.isnan(effort_nm)
    small = np.abs(np.nan_to_num(effort_nm)) <= tol_nm
    zero = np.all(small | ~present, axis=1) & np.any(present, axis=1)
    return np.sort(stamp_ns[zero])


def fault_spells(stamp_ns: IntArray, mode: NDArray[np.uint8], fault_mode: int) -> FaultSpells:
    """The runs of the FAULT mode in supervisor states sorted by stamp.

    Args:
        stamp_ns: Sorted supervisor-state stamps (n,).
        mode: Mode per state.
        fault_mode: Value of the FAULT mode.

    Returns:
        Each spell's first stamp, and the stamp of the state that left it
        (`OPEN_SPELL_END_NS` for a spell open at the end).
    """
    starts, stops = true_runs(mode == fault_mode)
    n = stamp_ns.shape[0]
    ends = [int(stamp_ns[b]) if b < n else OPEN_SPELL_END_NS for b in stops.tolist()]
    return FaultSpells(stamp_ns[starts].astype(np.int64), np.asarray(ends, dtype=np.int64))


def zero_torque_reaction_ns(fault_ns: int, zero_ns: IntArray) -> int | None:
    """Time from a fault's stamp to the first zero-torque state at or after it.

    Args:
        fault_ns: Stamp of the fault.
        zero_ns: Sorted stamps of the zero-torque states (`zero_torque_stamps`).

    Returns:
        Nanoseconds, or None when no zero-torque state follows.
    """
    i = int(np.searchsorted(zero_ns, fault_ns, side="left"))
    return int(zero_ns[i]) - fault_ns if i < zero_ns.shape[0] else None


def supervisor_reaction_ns(
    fault_ns: int, spells: FaultSpells, lead_ns: int
) -> tuple[int | None, bool]:
    """Time from a fault's stamp to the start of the supervisor's FAULT that answers it.

    Args:
        fault_ns: Stamp of the fault.
        spells: The supervisor's FAULT spells (`fault_spells`).
        lead_ns: A spell starting up to this long before the fault still answers it.

    Returns:
        Nanoseconds to the first spell starting at or after ``fault_ns - lead_ns``
        (None if none), and whether the supervisor was in FAULT since earlier (a spell
        that began before that and had not ended at the fault: then None).
    """
    earliest = fault_ns - lead_ns
    before = spells.start_ns < earliest
    if bool(np.any(before & (spells.end_ns > fault_ns))):
        return None, True
    later = spells.start_ns[~before]
    return (int(later.min()) - fault_ns if later.size else None), False


def safety_verdict(faults: int, nodes: dict[str, NodeLiveness]) -> tuple[str, bool | None]:
    """The verdict line, and whether every node stayed alive (None if it cannot be told).

    Args:
        faults: Number of latched faults.
        nodes: Liveness per status name.

    Returns:
        ``every node stayed alive; N latched faults``, or which nodes did not (and which
        are unknown), and `SafetySection.every_node_alive`.
    """
    silent = [f"{k} ({v.note})" for k, v in nodes.items() if v.liveness is Liveness.SILENT]
    unknown = [f"{k} ({v.note})" for k, v in nodes.items() if v.liveness is Liveness.UNKNOWN]
    every: bool | None
    if silent:
        parts, every = ["did not stay alive: " + ", ".join(silent)], False
    elif not nodes:
        parts, every = ["no node status to judge"], None
    elif unknown:
        parts, every = ["every node with enough statuses stayed alive"], None
    else:
        parts, every = ["every node stayed alive"], True
    if unknown:
        parts.append("liveness unknown: " + ", ".join(unknown))
    parts.append(f"{faults} latched fault{'s' if faults != 1 else ''}")
    return "; ".join(parts), every


def reaction_rule(cfg: MetricsConfig) -> str:
    """The reaction-time rule, as the report states it."""
    return (
        "from the fault's stamp: to the first joint state with |effort| <= "
        f"{cfg.zero_torque_tol_nm:g} N·m at every joint (joint-driver faults); to the "
        "start of the supervisor's next FAULT spell starting at most "
        f"{cfg.supervisor_fault_lead_s * 1e3:g} ms before it (faults of "
        f"{', '.join(sorted(interfaces.LOOP_ROLES))})"
    )


def safety_metrics(
    samples: Sequence[DiagnosticSample],
    t0_ns: int,
    end_ns: int,
    cfg: MetricsConfig,
    zero_ns: IntArray | None = None,
    spells: FaultSpells | None = None,
    clock: ClockWindow = ANY_CLOCK,
) -> SafetySection:
    """Latched faults with their reaction times, and the liveness of every status name.

    Args:
        samples: Status entries, in any order.
        t0_ns: Time origin.
        end_ns: End of the recording (the last joint state).
        cfg: Thresholds.
        zero_ns: Sorted stamps of the zero-torque joint states (`zero_torque_stamps`);
            None leaves the zero-torque times out.
        spells: The supervisor's FAULT spells; None without supervisor states.
        clock: Stamps outside it are off the joint states' clock.

    Returns:
        The section.
    """
    lead_ns = round(cfg.supervisor_fault_lead_s * interfaces.NS_PER_S)
    faults: list[LatchedFault] = []
    for f in latched_faults(samples):
        ok = clock.holds(f.stamp_ns)
        zero = None
        if ok and zero_ns is not None and f.role == interfaces.ROLE_JOINT_DRIVER:
            zero = zero_torque_reaction_ns(f.stamp_ns, zero_ns)
        sup, already = None, False
        if ok and spells is not None and f.role in interfaces.LOOP_ROLES:
            sup, already = supervisor_reaction_ns(f.stamp_ns, spells, lead_ns)
        faults.append(
            LatchedFault(
                t_s=finite((f.stamp_ns - t0_ns) * 1e-9) if ok else None,
                node=f.name,
                role=f.role,
                code=f.code,
                reason=f.reason,
                fault_count=f.fault_count,
                zero_torque_ms=finite(zero * 1e-6) if zero is not None else None,
                supervisor_fault_ms=finite(sup * 1e-6) if sup is not None else None,
                supervisor_already_in_fault=already,
            )
        )
    nodes, off_clock = status_liveness(samples, t0_ns, end_ns, cfg, clock)
    verdict, every = safety_verdict(len(faults), nodes)
    return SafetySection(
        verdict=verdict,
        every_node_alive=every,
        latched_faults=len(faults),
        faults=faults,
        nodes=nodes,
        off_clock_samples=off_clock,
        supervisor_states=spells is not None,
        reaction_rule=reaction_rule(cfg),
        liveness_rule=liveness_rule(cfg),
    )


def clock_window(data: ExoBagData) -> ClockWindow:
    """The bag's joint states' clock: their span widened by the bag's duration (>= 1 s)."""
    stamp = data.joint_states.stamp_ns
    first = int(stamp.min()) if stamp.size else data.t0_ns
    last = int(stamp.max()) if stamp.size else data.t0_ns
    margin_ns = max(data.info.duration_s, 1.0) * interfaces.NS_PER_S
    return ClockWindow(first - margin_ns, last + margin_ns)


def safety_section(data: ExoBagData, cfg: MetricsConfig) -> SafetySection | None:
    """Safety figures of the bag's ``/diagnostics``, joint states and supervisor states.

    Args:
        data: The bag.
        cfg: Thresholds.

    Returns:
        The section, or None without ``/diagnostics``.
    """
    if data.diagnostics is None:
        return None
    js = data.joint_states
    clock = clock_window(data)
    spells = None
    sup = data.supervisor
    if sup is not None:
        keep = np.flatnonzero((sup.stamp_ns >= clock.lo_ns) & (sup.stamp_ns <= clock.hi_ns))
        keep = keep[np.argsort(sup.stamp_ns[keep], kind="stable")]
        spells = fault_spells(sup.stamp_ns[keep], sup.mode[keep], sup.mode_value("FAULT"))
    zero_ns = zero_torque_stamps(js.stamp_ns, js.effort_nm, cfg.zero_torque_tol_nm)
    end_ns = int(js.stamp_ns.max()) if js.stamp_ns.size else data.t0_ns
    return safety_metrics(data.diagnostics.samples, data.t0_ns, end_ns, cfg, zero_ns, spells, clock)
