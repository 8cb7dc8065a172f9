"""The safety section of exo_control.analysis on synthetic statuses with known answers.

Statuses are built the way the loop's nodes publish them (a periodic status, an at-once
one when a fault latches, ``role``/``fault_code``/``fault_count`` KeyValues); joint
states and supervisor states are 1 kHz and 10 Hz arrays. Times are whole milliseconds,
so reaction times are exact.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.metrics import compute_metrics
from exo_control.analysis.report import render_markdown, summary_text
from exo_control.analysis.sections import Section
from exo_control.analysis.sections.liveness import (
    ClockWindow,
    Liveness,
    node_liveness,
    status_liveness,
)
from exo_control.analysis.sections.safety import (
    OPEN_SPELL_END_NS,
    FaultSpells,
    fault_spells,
    latched_faults,
    safety_metrics,
    supervisor_reaction_ns,
    zero_torque_reaction_ns,
    zero_torque_stamps,
)
from exo_control.analysis.series import (
    BagInfo,
    DiagnosticSample,
    DiagnosticSeries,
    ExoBagData,
    JointStateSeries,
    SupervisorSeries,
)
from exo_core.interfaces import DiagnosticLevel, Mode

T0_NS = 1_000 * 1_000_000_000
MS = 1_000_000
END_MS = 10_000
DRIVER = "exo_sim: sim_joint_driver"
CONTROLLER = "exo_control: impedance_controller"
SUPERVISOR = "exo_control: trajectory_supervisor"
CFG = MetricsConfig()
OK, ERROR = int(DiagnosticLevel.OK), int(DiagnosticLevel.ERROR)


def status(
    t_ms: int,
    name: str = DRIVER,
    level: int = OK,
    message: str = "running",
    *,
    role: str | None = "joint_driver",
    code: str = "",
    count: int | None = 0,
) -> DiagnosticSample:
    """One status as a loop node publishes it (no ``role`` or count when None)."""
    values = [("fault_code", code)]
    if role is not None:
        values.insert(0, ("role", role))
    if count is not None:
        values.append(("fault_count", str(count)))
    values.append(("steps", "123"))
    return DiagnosticSample(T0_NS + t_ms * MS, name, level, message, "hw", tuple(values))


def latched(
    t_ms: int, message: str, code: str, count: int, name: str = DRIVER, role: str = "joint_driver"
) -> DiagnosticSample:
    """A status at ERROR reporting a latched fault."""
    return status(t_ms, name, ERROR, message, role=role, code=code, count=count)


def periodic(
    name: str, role: str | None, first_ms: int, last_ms: int, period_ms: int = 1000
) -> list[DiagnosticSample]:
    """OK statuses every `period_ms` from `first_ms` to `last_ms` (inclusive)."""
    return [status(t, name, role=role) for t in range(first_ms, last_ms + 1, period_ms)]


def joint_states(zero_from_ms: int | None) -> JointStateSeries:
    """1 kHz joint states to END_MS: torque 1.5 N·m until `zero_from_ms`, then zero."""
    stamp = T0_NS + np.arange(END_MS + 1, dtype=np.int64) * MS
    effort = np.full((stamp.size, 3), 1.5)
    if zero_from_ms is not None:
        effort[zero_from_ms:] = 0.0
    zeros = np.zeros((stamp.size, 3))
    return JointStateSeries(stamp, stamp + 200_000, ("hip", "knee", "ankle"), zeros, zeros, effort)


def supervisor(fault_from_ms: int | None, fault_to_ms: int | None = None) -> SupervisorSeries:
    """10 Hz supervisor states in WALK, FAULT from `fault_from_ms` (an at-once state)."""
    ms = set(range(0, END_MS + 1, 100))
    ms |= {t for t in (fault_from_ms, fault_to_ms) if t is not None}
    t_ms = np.array(sorted(ms), dtype=np.int64)
    mode = np.full(t_ms.size, Mode.WALK, dtype=np.uint8)
    if fault_from_ms is not None:
        stop = fault_to_ms if fault_to_ms is not None else END_MS + 1
        mode[(t_ms >= fault_from_ms) & (t_ms < stop)] = Mode.FAULT
    stamp = T0_NS + t_ms * MS
    m = t_ms.size
    return SupervisorSeries(
        stamp,
        stamp + 50_000,
        mode,
        np.zeros(m, dtype=np.int64),
        np.zeros(m, dtype=np.int64),
        np.zeros(m, dtype=np.bool_),
        tuple("walk" for _ in range(m)),
        tuple("fault" if x == Mode.FAULT else "" for x in mode),
    )


def bag(
    samples: list[DiagnosticSample], sup: SupervisorSeries | None, zero_from_ms: int | None
) -> ExoBagData:
    """An ExoBagData with these statuses, joint states and supervisor states."""
    return ExoBagData(
        info=BagInfo("/runs/s/bag", "mcap", END_MS * 1e-3, {}, {}),
        t0_ns=T0_NS,
        joint_states=joint_states(zero_from_ms),
        supervisor=sup,
        diagnostics=DiagnosticSeries(tuple(samples)),
    )


def driver_fault_statuses() -> list[DiagnosticSample]:
    """The driver latches an e-stop at 3.500 s: at once, then in every periodic status."""
    reason, code = "emergency stop (service)", "emergency_stop"
    return [
        *periodic(DRIVER, "joint_driver", 0, 3000),
        latched(3500, reason, code, 1),  # at once
        *(latched(t, reason, code, 1) for t in range(4000, END_MS + 1, 1000)),
    ]


def test_diagnostic_sample_keeps_its_key_values() -> None:
    s = status(0, code="position_limit", count=2)
    assert s.value("role") == "joint_driver"
    assert s.value("fault_code") == "position_limit"
    assert s.value("fault_count") == "2"
    assert s.value("gate") is None


def test_driver_fault_reaction_times_are_exact() -> None:
    data = bag(driver_fault_statuses(), supervisor(3520), zero_from_ms=3501)
    m = compute_metrics(data)
    assert m.safety is not None
    (f,) = m.safety.faults
    assert (f.t_s, f.node, f.role, f.code, f.fault_count) == (
        3.5,
        DRIVER,
        "joint_driver",
        "emergency_stop",
        1,
    )
    assert f.reason == "emergency stop (service)"
    assert f.zero_torque_ms == 1.0  # exact: integer nanoseconds
    assert f.supervisor_fault_ms == 20.0
    assert not f.supervisor_already_in_fault
    assert m.safety.latched_faults == 1 and m.safety.supervisor_states


def test_zero_torque_counts_only_states_at_or_after_the_fault() -> None:
    # Torque was already zero before the fault (driver idle), then ran, then faulted.
    js = joint_states(zero_from_ms=3501)
    effort = js.effort_nm.copy()
    effort[:1000] = 0.0
    effort[3501:3600, 1] = np.nan  # a state without the knee: zero at the joints it has
    effort[3600:3605] = np.nan  # a state without any effort: not a zero-torque state
    zero = zero_torque_stamps(js.stamp_ns, effort, tol_nm=1e-9)
    assert zero[0] == T0_NS and zero[1000] == T0_NS + 3501 * MS
    assert T0_NS + 3600 * MS not in zero
    out = safety_metrics(driver_fault_statuses(), T0_NS, T0_NS + END_MS * MS, CFG, zero)
    assert out.faults[0].zero_torque_ms == 1.0
    # At or after: a zero-torque state stamped with the fault itself answers it at once.
    assert zero_torque_reaction_ns(T0_NS + 3501 * MS, zero) == 0
    assert zero_torque_reaction_ns(T0_NS + END_MS * MS + 1, zero) is None
    never = zero_torque_stamps(js.stamp_ns, js.effort_nm + 1.0, tol_nm=1e-9)
    out = safety_metrics(driver_fault_statuses(), T0_NS, T0_NS + END_MS * MS, CFG, never)
    assert out.faults[0].zero_torque_ms is None


def test_second_fault_after_a_reset_is_a_new_count() -> None:
    reason, code = "knee past its range", "position_limit"
    samples = [
        *periodic(DRIVER, "joint_driver", 0, 2000),
        latched(2500, reason, code, 1),
        latched(3000, reason, code, 1),
        status(3400, count=1),  # reset: OK, the count stays
        latched(3450, reason, code, 1),  # reported before the reset, arrives after it
        status(4000, count=1),
        latched(6200, reason, code, 2),  # a new fault
        latched(7000, reason, code, 2),
    ]
    faults = latched_faults(samples)
    assert [(f.stamp_ns, f.fault_count) for f in faults] == [
        (T0_NS + 2500 * MS, 1),
        (T0_NS + 6200 * MS, 2),
    ]


def test_error_repeated_with_the_same_count_is_one_fault() -> None:
    samples = [
        status(t, level=ERROR, message="late", code="setpoint_expired", count=3)
        for t in range(0, 5000, 1000)
    ]
    (f,) = latched_faults(list(reversed(samples)))  # arrival order does not matter
    assert f.stamp_ns == T0_NS and f.fault_count == 3 and f.code == "setpoint_expired"


def test_a_restarted_node_counts_from_zero_again() -> None:
    samples = [
        latched(1000, "oscillation", "oscillation", 1),
        status(2000, count=0),  # the node restarted: its count starts over
        latched(3000, "oscillation", "oscillation", 1),
    ]
    assert [f.stamp_ns for f in latched_faults(samples)] == [T0_NS + 1000 * MS, T0_NS + 3000 * MS]


def test_status_without_fault_count_falls_back_on_the_code() -> None:
    def other(t_ms: int, level: int, code: str) -> DiagnosticSample:
        return status(t_ms, "old_driver", level, f"code {code!r}", role=None, code=code, count=None)

    samples = [
        other(0, OK, ""),
        other(1000, ERROR, "emergency_stop"),  # turns ERROR with a code: a fault
        other(2000, ERROR, "emergency_stop"),  # the same: no new fault
        other(3000, ERROR, "second_source"),  # another code while at ERROR: a new one
        other(4000, OK, ""),
        other(5000, ERROR, ""),  # ERROR with no code: not a latched fault
        other(6000, OK, ""),
        other(7000, ERROR, "emergency_stop"),
    ]
    faults = latched_faults(samples)
    assert [(f.stamp_ns - T0_NS) // MS for f in faults] == [1000, 3000, 7000]
    assert [f.code for f in faults] == ["emergency_stop", "second_source", "emergency_stop"]
    assert all(f.fault_count is None and f.role == "" for f in faults)
    # The supervisor's ERROR (FAULT) has no role and no fault_code: never a latched fault.
    sup = [status(t, SUPERVISOR, ERROR, "FAULT", role=None, count=None) for t in (0, 1000)]
    assert latched_faults(sup) == []


def test_node_that_stops_halfway_is_not_alive_and_its_gap_is_reported() -> None:
    samples = [
        *periodic(DRIVER, "joint_driver", 0, END_MS),
        *periodic(CONTROLLER, "controller", 0, 5000),
    ]
    out = safety_metrics(samples, T0_NS, T0_NS + END_MS * MS, CFG)
    drv, ctl = out.nodes[DRIVER], out.nodes[CONTROLLER]
    assert drv.liveness is Liveness.ALIVE and drv.alive_to_end and drv.silent_gaps == []
    assert ctl.liveness is Liveness.SILENT and ctl.alive_to_end is False
    assert ctl.median_period_s == 1.0 and ctl.last_s == 5.0
    gap = ctl.largest_gap
    assert gap is not None and (gap.start_s, gap.end_s, gap.duration_s, gap.to_end) == (
        5.0,
        10.0,
        5.0,
        True,
    )
    assert ctl.silent_gaps == []  # 5 periods: not longer than 5
    assert ctl.note == "stopped at 5.000 s, 5 s before the end"
    assert out.every_node_alive is False
    assert out.verdict == (
        f"did not stay alive: {CONTROLLER} (stopped at 5.000 s, 5 s before the end); "
        "0 latched faults"
    )


def test_silent_gap_in_the_middle_is_not_staying_alive() -> None:
    t_s = np.array([0.0, 1.0, 2.0, 3.0, 9.5, 10.0])  # 6.5 s of silence, back before the end
    out = node_liveness(t_s, 10.0, "controller", CFG)
    assert out.alive_to_end is True and out.liveness is Liveness.SILENT
    assert [(g.start_s, g.duration_s, g.to_end) for g in out.silent_gaps] == [(3.0, 6.5, False)]
    assert out.note == "1 silent gap, longest 6.5 s at 3.000 s"
    steady = node_liveness(np.arange(11, dtype=np.float64), 10.0, "controller", CFG)
    assert steady.liveness is Liveness.ALIVE and steady.note == ""


def test_node_with_two_statuses_is_unknown() -> None:
    samples = [*periodic(DRIVER, "joint_driver", 0, END_MS), *periodic("late_node", None, 0, 1000)]
    out = safety_metrics(samples, T0_NS, T0_NS + END_MS * MS, CFG)
    late = out.nodes["late_node"]
    assert late.liveness is Liveness.UNKNOWN and late.alive_to_end is None
    assert late.samples == 2 and late.note == "2 statuses, fewer than 3"
    assert out.every_node_alive is None
    assert out.verdict == (
        "every node with enough statuses stayed alive; liveness unknown: late_node "
        "(2 statuses, fewer than 3); 0 latched faults"
    )
    frozen = node_liveness(np.full(5, 4.0), 10.0, "", CFG)  # stamps that never advance
    assert frozen.liveness is Liveness.UNKNOWN and frozen.note == "its stamps never advance"


def test_liveness_is_the_same_at_any_simulation_pace() -> None:
    # A node that stops 4 periods before the end is silent, one that stops 2 is alive,
    # whether the status period is 1 s (real time) or 0.25 s or 7 s of simulated time.
    for period in (1.0, 0.25, 7.0):
        t_s = np.asarray(np.arange(8) * period, dtype=np.float64)
        stops_early = node_liveness(t_s[:6], 9 * period, "", CFG)
        stops_late = node_liveness(t_s, 9 * period, "", CFG)
        assert stops_early.liveness is Liveness.SILENT, period
        assert stops_late.liveness is Liveness.ALIVE, period
        assert stops_early.median_period_s == pytest.approx(period)


def test_statuses_off_the_joint_state_clock_are_left_out() -> None:
    # In lockstep a controller with no state yet stamps with wall time (~1.8e9 s).
    wall = [
        dataclasses.replace(s, stamp_ns=1_797_000_000 * 10**9 + s.stamp_ns)
        for s in periodic(CONTROLLER, "controller", 0, 1000)
    ]
    samples = [*wall, *periodic(CONTROLLER, "controller", 2000, END_MS)]
    clock = ClockWindow(T0_NS - 10e9, T0_NS + 20e9)
    nodes, off = status_liveness(samples, T0_NS, T0_NS + END_MS * MS, CFG, clock)
    assert off == 2
    ctl = nodes[CONTROLLER]
    assert ctl.samples == 9 and ctl.last_s == 10.0 and ctl.liveness is Liveness.ALIVE
    nodes, off = status_liveness(samples, T0_NS, T0_NS + END_MS * MS, CFG)
    wall_last = nodes[CONTROLLER].last_s
    assert off == 0 and wall_last is not None and wall_last > 1e9  # the wall stamps sort last


def test_without_supervisor_states_there_is_no_supervisor_reaction() -> None:
    m = compute_metrics(bag(driver_fault_statuses(), None, zero_from_ms=3501))
    assert m.safety is not None and not m.safety.supervisor_states
    (f,) = m.safety.faults
    assert f.supervisor_fault_ms is None and not f.supervisor_already_in_fault
    assert f.zero_torque_ms == 1.0
    assert "No supervisor states" in render_markdown(m, {})


def test_supervisor_reaction_window() -> None:
    def spells(*pairs: tuple[int, int | None]) -> FaultSpells:
        return FaultSpells(
            np.array([T0_NS + a * MS for a, _ in pairs], dtype=np.int64),
            np.array(
                [T0_NS + b * MS if b is not None else OPEN_SPELL_END_NS for _, b in pairs],
                dtype=np.int64,
            ),
        )

    fault_ns, lead_ns = T0_NS + 5000 * MS, 50 * MS
    # The supervisor faulted on the at-once status 30 ms before the status stamped here.
    assert supervisor_reaction_ns(fault_ns, spells((4970, None)), lead_ns) == (-30 * MS, False)
    # A spell 60 ms before that ended before the fault is not the answer; the next one is.
    assert supervisor_reaction_ns(fault_ns, spells((4940, 4990), (5500, None)), lead_ns) == (
        500 * MS,
        False,
    )
    # Already in FAULT since long before: nothing to time.
    assert supervisor_reaction_ns(fault_ns, spells((1000, None)), lead_ns) == (None, True)
    assert supervisor_reaction_ns(fault_ns, spells(), lead_ns) == (None, False)
    # The same from supervisor states, through fault_spells.
    sup = supervisor(4970, 6000)
    built = fault_spells(sup.stamp_ns, sup.mode, int(Mode.FAULT))
    assert built.start_ns.tolist() == [T0_NS + 4970 * MS]
    assert built.end_ns.tolist() == [T0_NS + 6000 * MS]
    assert fault_spells(*_open_fault()).end_ns.tolist() == [OPEN_SPELL_END_NS]


def _open_fault() -> tuple[np.ndarray, np.ndarray, int]:
    sup = supervisor(9000)
    return sup.stamp_ns, sup.mode, int(Mode.FAULT)


def test_controller_fault_gets_only_the_supervisor_reaction() -> None:
    reason, code = "no reference for 1.0 s", "supervisor_silent"
    samples = [
        *periodic(CONTROLLER, "controller", 0, 4000),
        *(latched(t, reason, code, 1, CONTROLLER, "controller") for t in (4321, 5000, 6000)),
        *periodic(CONTROLLER, "controller", 7000, END_MS),
    ]
    m = compute_metrics(bag(samples, supervisor(4330), zero_from_ms=4322))
    assert m.safety is not None
    (f,) = m.safety.faults
    assert f.role == "controller" and f.zero_torque_ms is None
    assert f.supervisor_fault_ms == 9.0


def test_section_is_wired_rendered_and_skipped_without_diagnostics() -> None:
    samples = [
        *driver_fault_statuses(),
        *periodic(CONTROLLER, "controller", 0, 5000),
        *periodic(SUPERVISOR, None, 0, END_MS),
    ]
    m = compute_metrics(bag(samples, supervisor(3520), zero_from_ms=3501))
    tree = m.to_dict()
    assert list(tree)[-2:] == ["safety", "skipped"]
    safety = tree["safety"]
    assert safety["latched_faults"] == 1
    assert safety["faults"][0]["zero_torque_ms"] == 1.0
    assert safety["nodes"][CONTROLLER]["liveness"] == "silent"
    assert safety["nodes"][SUPERVISOR]["role"] == ""
    report = render_markdown(m, {})
    assert "| Safety | computed |" in report
    section = report[report.index("## Safety") :]
    assert f"Verdict: **did not stay alive: {CONTROLLER}" in section
    assert "| 3.5 | exo_sim: sim_joint_driver | joint_driver | emergency_stop | 1 |" in section
    assert "| 1 | 20 |" in section  # reaction times in ms
    assert f"| {CONTROLLER} | controller | 6 | 1 | 5 | 5 to end |" in section
    assert "safety: did not stay alive" in summary_text(m)

    skipped = compute_metrics(
        dataclasses.replace(m_data := bag([], None, None), diagnostics=None, absent={})
    )
    assert skipped.safety is None
    assert skipped.skipped[Section.SAFETY] == "diagnostics not available"
    assert "| Safety | skipped: diagnostics not available |" in render_markdown(skipped, {})
    empty = compute_metrics(m_data)
    assert empty.safety is not None and empty.safety.verdict == (
        "no node status to judge; 0 latched faults"
    )
