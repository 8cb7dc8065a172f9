"""Metrics of exo_control.analysis on synthetic arrays with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.plots import envelope
from exo_control.analysis.sections.cables import cable_metrics
from exo_control.analysis.sections.common import align_zoh, hysteresis_mask, rms, true_runs
from exo_control.analysis.sections.diagnostics import diagnostic_metrics
from exo_control.analysis.sections.faults import fault_metrics
from exo_control.analysis.sections.gait import (
    Stride,
    asymmetry_index_pct,
    cadence_steps_per_min,
    gait_events,
    gait_metrics,
    phase_runs,
    strides_from_events,
)
from exo_control.analysis.sections.joint_limits import joint_limit_metrics
from exo_control.analysis.sections.segments import (
    Segment,
    reference_segments,
    segment_metrics,
    settling_time_s,
    supervisor_segments,
)
from exo_control.analysis.sections.timing import command_latency, command_timing, period_stats
from exo_control.analysis.sections.torque import torque_metrics
from exo_control.analysis.sections.tracking import tracking_metrics
from exo_control.analysis.series import DiagnosticSample
from exo_core.interfaces import GaitPhase

LOADING, MID, TERMINAL, SWING = (
    GaitPhase.LOADING,
    GaitPhase.MID_STANCE,
    GaitPhase.TERMINAL_STANCE,
    GaitPhase.SWING,
)


def test_rms_of_sine_over_whole_periods() -> None:
    t = np.arange(0, 2.0, 1e-4)
    amp = 0.3
    x = amp * np.sin(2 * np.pi * 5.0 * t)
    assert rms(x)[()] == pytest.approx(amp / math.sqrt(2), rel=1e-9)
    both = np.stack([x, 2 * x], axis=1)
    np.testing.assert_allclose(rms(both), [amp / math.sqrt(2), 2 * amp / math.sqrt(2)])


def test_rms_ignores_nan() -> None:
    assert rms(np.array([3.0, np.nan, 4.0, np.nan]))[()] == pytest.approx(math.sqrt(12.5))


def test_tracking_metrics_of_known_sine_error() -> None:
    t = np.arange(0, 1.0, 1e-3)
    q_ref = np.zeros((t.size, 2))
    q = np.stack([0.01 * np.sin(2 * np.pi * 5 * t), np.full(t.size, -0.02)], axis=1)
    out = tracking_metrics(q_ref, q, ("hip", "knee"))
    assert out["hip"].rms_error_rad == pytest.approx(0.01 / math.sqrt(2), rel=1e-9)
    assert out["hip"].max_abs_error_rad == pytest.approx(0.01, rel=1e-12)  # peak on the grid
    assert out["knee"].mean_error_rad == pytest.approx(0.02)  # e = q_ref - q
    assert out["knee"].rms_error_deg == pytest.approx(math.degrees(0.02))


def test_settling_time_of_exponential_is_tau_ln50() -> None:
    tau, dt = 0.25, 1e-4
    t = np.arange(0, 3.0, dt)
    q = 1.0 - np.exp(-t / tau)
    got = settling_time_s(t, q, 1.0, 0.02)
    assert got == pytest.approx(tau * math.log(50.0), abs=dt)


def test_settling_time_edge_cases() -> None:
    t = np.linspace(0, 1, 11)
    assert settling_time_s(t, np.ones(11), 1.0, 0.01) == 0.0
    assert settling_time_s(t, np.zeros(11), 1.0, 0.01) is None
    q = np.ones(11)
    q[4] = 0.0  # last excursion at sample 4: settled from sample 5
    assert settling_time_s(t, q, 1.0, 0.01) == pytest.approx(0.5)


def _steps(
    t: np.ndarray, edges_s: list[float], targets: list[float], tau: float
) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-constant reference and a first-order response to it."""
    ref = np.zeros(t.size)
    q = np.zeros(t.size)
    q0 = 0.0
    for k, edge in enumerate(edges_s):
        end = edges_s[k + 1] if k + 1 < len(edges_s) else math.inf
        sel = (t >= edge) & (t < end)
        ref[sel] = targets[k]
        q[sel] = targets[k] + (q0 - targets[k]) * np.exp(-(t[sel] - edge) / tau)
        q0 = float(q[sel][-1])
    return ref, q


def test_segment_end_error_settling_and_overshoot() -> None:
    dt, tau = 1e-3, 0.1
    t = np.arange(0, 6.0, dt)
    ref, q = _steps(t, [0.0, 2.0, 4.0], [0.5, -0.25, -0.25], tau)  # no change at 4 s
    segs = reference_segments(t, ref[:, None])
    assert [(s.start, s.stop) for s in segs] == [(0, 2000), (2000, 6000)]
    cfg = MetricsConfig()
    out = segment_metrics(t, ref[:, None], q[:, None], segs, ("hip",), cfg)
    first = out[0].joints["hip"]
    assert first.target_rad == 0.5
    assert first.step_rad == pytest.approx(0.5)
    assert first.end_error_rad == pytest.approx(0.5 * math.exp(-1.999 / tau), rel=1e-9)
    assert first.settling_time_s == pytest.approx(tau * math.log(50.0), abs=dt)
    assert first.overshoot_pct == pytest.approx(0.0)
    second = out[1].joints["hip"]
    assert second.step_rad == pytest.approx(-0.75, rel=1e-6)
    assert second.settled and second.is_step
    assert out[1].start_s == pytest.approx(2.0)


def test_overshoot_of_underdamped_step() -> None:
    t = np.arange(0, 5.0, 1e-3)
    zeta, wn = 0.3, 8.0
    wd = wn * math.sqrt(1 - zeta**2)
    q = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    out = segment_metrics(
        t,
        np.ones((t.size, 1)),
        q[:, None],
        [Segment(0, t.size, "s")],
        ("hip",),
        MetricsConfig(),
    )
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert out[0].joints["hip"].overshoot_pct == pytest.approx(expected, rel=1e-3)


def test_reference_segments_from_steps_and_ramps() -> None:
    t = np.arange(0, 9.0, 1e-3)
    ref = np.zeros((t.size, 2))
    ref[3000:, 0] = 0.3  # a step at 3 s
    ramp = (t >= 6.0) & (t < 6.2)
    ref[ramp, 1] = (t[ramp] - 6.0) * 2.0  # a 0.2 s ramp at 6 s is one transition
    ref[t >= 6.2, 1] = 0.4
    segs = reference_segments(t, ref, merge_gap_s=0.05)
    assert [s.start for s in segs] == [0, 3000, 6001]  # first sample off the old value
    assert segs[-1].stop == t.size


def test_reference_segments_drop_walking() -> None:
    t = np.arange(0, 4.0, 1e-3)
    ref = np.sin(2 * np.pi * t)[:, None]  # always moving: no step segment after the start
    assert len(reference_segments(t, ref)) <= 1


def test_supervisor_segments_only_in_step_test() -> None:
    t = np.arange(0, 10.0, 1e-3)
    sup_t = np.array([0.0, 1.0, 4.0, 7.0, 9.0])
    mode = np.array([1, 2, 2, 2, 4], dtype=np.uint8)  # HOLD, then 3 steps, then FAULT
    seg = np.array([0, 0, 1, 2, 2])
    segs = supervisor_segments(t, sup_t, mode, seg, np.zeros(5, dtype=np.int64))
    assert [(s.start, s.stop) for s in segs] == [(1000, 4000), (4000, 7000), (7000, 9000)]


def test_true_runs_and_hysteresis() -> None:
    starts, stops = true_runs(np.array([0, 1, 1, 0, 1, 0, 0, 1], dtype=bool))
    assert starts.tolist() == [1, 4, 7] and stops.tolist() == [3, 5, 8]
    d = np.array([6.0, 4.9, 5.2, 4.9, 5.6, 4.0, 7.0])  # margin 5, leave above 5.5
    state = hysteresis_mask(d < 5.0, d > 5.5)
    assert state.tolist() == [False, True, True, True, False, True, False]


def test_joint_limit_events_with_hysteresis() -> None:
    t = np.arange(0, 4.0, 1e-3)
    knee = -np.radians(10) * np.abs(np.sin(np.pi * t / 2))  # at 0 deg (the limit) at 0, 2, 4 s
    knee[3500] = math.radians(1.0)  # one sample of hyperextension
    cfg = MetricsConfig()
    out, events = joint_limit_metrics(t, knee[:, None], ("knee",), cfg, 1e-3)
    got = out["knee"]
    assert got.proximity_events == 4  # near 0 s, 2 s, the spike at 3.5 s, and before 4 s
    assert got.violation_samples == 1 and got.violation_events == 1
    assert got.min_margin_rad == pytest.approx(-math.radians(1.0))
    assert sum(e.kind == "limit_violation" for e in events) == 1


def test_period_stats_counts_missed_periods() -> None:
    stamps = (np.arange(1000) * 1_000_000).astype(np.int64)
    stamps = np.delete(stamps, [100, 101, 102, 500])  # 3 missed, then 1 missed
    out = period_stats(stamps, 1e-3)
    assert out.missed_periods == 4 and out.gaps_over_1p5_period == 2
    assert out.max_ms == pytest.approx(4.0)
    assert out.jitter_max_ms == pytest.approx(3.0)
    assert out.non_increasing == 0


def test_latency_direct_and_via_receive_times() -> None:
    js_stamp = (np.arange(100) * 1_000_000).astype(np.int64)
    # shared clock: the command arrives 0.3 ms after the state stamp
    direct = command_latency(js_stamp + 300_000, js_stamp, js_stamp, js_stamp + 100_000)
    assert direct.method == "state_stamp_to_command_receive"
    np.testing.assert_allclose(direct.latency_s, 3e-4)
    # simulated stamps, wall-clock recorder: use the state's own receive time
    wall = 1_700_000_000_000_000_000 + js_stamp * 3
    via = command_latency(wall + 400_000, js_stamp, js_stamp, wall)
    assert via.method == "state_receive_to_command_receive"
    np.testing.assert_allclose(via.latency_s, 4e-4)
    assert via.unmatched_commands == 0


def test_latency_counts_only_the_first_answer_to_a_state() -> None:
    js_stamp = (np.arange(10) * 1_000_000).astype(np.int64)
    # states stop after #9; the controller repeats its safe output on #9 every 10 ms
    cmd_state = np.concatenate([js_stamp, np.full(5, js_stamp[-1])])
    cmd_recv = np.concatenate([js_stamp + 300_000, js_stamp[-1] + np.arange(1, 6) * 10_000_000])
    lat = command_latency(cmd_recv, cmd_state, js_stamp, js_stamp)
    assert lat.method == "state_stamp_to_command_receive"
    np.testing.assert_allclose(lat.latency_s[:10], 3e-4)
    assert np.all(np.isnan(lat.latency_s[10:]))


def test_command_timing_late_and_unanswered() -> None:
    js = (np.arange(10) * 1_000_000).astype(np.int64)
    state = np.delete(js, [4])  # state 4 never answered
    stamp = state.copy()
    stamp[2] += 1_500_000  # stamped 1.5 ms after its state: late
    timing, lat = command_timing(stamp, state + 200_000, state, js, js, 1e-3)
    assert timing.late_commands == 1
    assert timing.unanswered_states == 1
    assert timing.latency_p50_ms == pytest.approx(0.2)
    assert lat.shape == state.shape


def test_torque_metrics_and_saturation_events() -> None:
    n = 1000
    t = np.arange(n) * 1e-3
    g = np.full((n, 1), 2.0)
    pd = (10 * np.sin(2 * np.pi * t))[:, None]
    sat = np.zeros((n, 1), dtype=bool)
    sat[10:20] = sat[500:505] = True
    out = torque_metrics(pd + g, pd, g, sat, ("hip",), 1e-3)["hip"]
    assert out.peak_gravity_torque_nm == 2.0 and out.rms_gravity_torque_nm == 2.0
    assert out.peak_torque_nm == pytest.approx(12.0, rel=1e-4)
    assert out.rms_torque_nm == pytest.approx(math.sqrt(4 + 50), rel=1e-6)
    assert out.saturation_events == 2 and out.saturated_samples == 15
    assert out.saturated_time_s == pytest.approx(0.015)


def _phases(
    first_hs_ms: int, lengths_ms: tuple[int, int, int, int], total_ms: int
) -> tuple[np.ndarray, np.ndarray]:
    bounds = np.cumsum((0, *lengths_ms))
    ms = np.arange(0, total_ms, 10)
    rel = (ms - first_hs_ms) % bounds[-1]
    phase = 1 + np.searchsorted(bounds, rel, side="right") - 1
    return ms * 1e-3, phase.astype(np.uint8)


def test_cadence_from_heel_strikes() -> None:
    left = [0.2 + 1.2 * k for k in range(10)]
    right = [0.8 + 1.2 * k for k in range(10)]
    cadence, method = cadence_steps_per_min({"left": left, "right": right})
    assert cadence == pytest.approx(100.0)  # a step every 0.6 s
    assert method == "all_heel_strikes_over_span"
    one, method1 = cadence_steps_per_min({"left": left})
    assert one == pytest.approx(100.0) and method1 == "two_steps_per_mean_stride"
    assert cadence_steps_per_min({"left": [1.0]})[0] is None


def test_gait_phase_durations_strides_and_asymmetry() -> None:
    phases = {
        "left": _phases(200, (120, 360, 240, 480), 12_000),  # stride 1.2 s, stance 0.72 s
        "right": _phases(800, (120, 300, 240, 540), 12_000),  # stance 0.66 s, swing 0.54 s
    }
    out = gait_metrics(phases)
    left, right = out.sides["left"], out.sides["right"]
    assert left.stride_time_mean_s == pytest.approx(1.2)
    assert left.stance_time_mean_s == pytest.approx(0.72)
    assert left.swing_time_mean_s == pytest.approx(0.48)
    assert left.stance_pct == pytest.approx(60.0)
    assert left.stance_swing_ratio == pytest.approx(1.5)
    assert left.phase_durations_s["TERMINAL_STANCE"].mean_s == pytest.approx(0.24)
    assert right.stance_time_mean_s == pytest.approx(0.66)
    assert out.cadence_steps_per_min == pytest.approx(100.0)
    assert out.asymmetry_index_pct["stance_time"] == pytest.approx(0.06 / 0.69 * 100)
    assert out.asymmetry_index_pct["stride_time"] == pytest.approx(0.0, abs=1e-9)


def test_asymmetry_index() -> None:
    assert asymmetry_index_pct(0.6, 0.6) == 0.0
    assert asymmetry_index_pct(0.6, 0.4) == pytest.approx(40.0)
    assert asymmetry_index_pct(0.4, 0.6) == pytest.approx(40.0)
    assert asymmetry_index_pct(None, 0.6) is None
    assert asymmetry_index_pct(0.0, 0.0) is None


def test_phase_runs_first_and_last_are_incomplete() -> None:
    t = np.arange(10, dtype=np.float64)
    phase = np.array([4, 4, 1, 1, 2, 2, 3, 4, 4, 1], dtype=np.uint8)
    runs = phase_runs(t, phase)
    assert [r.phase for r in runs] == [4, 1, 2, 3, 4, 1]
    assert [r.complete for r in runs] == [False, True, True, True, True, False]
    assert runs[1].end_s - runs[1].start_s == 2.0
    strikes, offs = gait_events(runs)
    assert strikes == [2.0, 9.0] and offs == [7.0]
    assert strides_from_events(strikes, offs) == [Stride(2.0, 7.0, 9.0)]


def test_cable_bounds_and_residual() -> None:
    n = 200
    t = np.arange(n, dtype=np.float64) * 0.01
    f = np.full((n, 2), 50.0)
    f[20:25, 0] = 6.0
    f[100:102, 1] = 101.0
    feasible = np.ones(n, dtype=bool)
    feasible[20:25] = False
    res = np.full(n, 0.01)
    res[20:25] = 0.4
    out = cable_metrics(
        t,
        f,
        np.full(n, 7.0),
        np.full(n, 100.0),
        res,
        feasible,
        ("a", "b"),
        np.ones((n, 1)),
        np.ones((n, 1)) * 0.9,
        ("hip",),
    )
    assert out.cables["a"].below_min_samples == 5 and out.cables["a"].min_margin_n == -1.0
    assert out.cables["b"].above_max_samples == 2 and out.cables["b"].violation_events == 1
    assert out.violation_samples == 7 and out.infeasible_samples == 5
    assert out.residual_norm_max_nm == pytest.approx(0.4)
    assert out.torque_error_max_nm["hip"] == pytest.approx(0.1)
    assert out.events.total == 3 and out.events.to_dict()["listed"] == 3  # a, b, infeasible
    assert sum(e.kind == "allocation_infeasible" for e in out.events.events) == 1


def test_fault_periods_and_mode_time() -> None:
    t = np.array([0.0, 1.0, 2.0, 2.5, 3.0, 5.0])
    mode = np.array([0, 2, 4, 4, 1, 4], dtype=np.uint8)
    reasons = ["", "", "torque limit", "torque limit", "", "watchdog"]
    out = fault_metrics(t, mode, reasons, end_s=6.0)
    assert out.fault_count == 2
    assert [(p.start_s, p.end_s, p.reason, p.open) for p in out.fault_periods] == [
        (2.0, 3.0, "torque limit", False),
        (5.0, 6.0, "watchdog", True),
    ]
    assert out.fault_time_s == pytest.approx(2.0)
    assert out.mode_time_s["STEP_TEST"] == pytest.approx(1.0)
    assert [c.to_mode for c in out.mode_changes] == ["STEP_TEST", "FAULT", "HOLD", "FAULT"]


def test_diagnostic_levels_and_events() -> None:
    s = 1_000_000_000
    samples = [
        DiagnosticSample(0 * s, "ctl", 0, "ok", ""),
        DiagnosticSample(1 * s, "ctl", 1, "late", ""),
        DiagnosticSample(2 * s, "ctl", 1, "late", ""),  # same level and message: no event
        DiagnosticSample(3 * s, "ctl", 2, "fault", ""),
        DiagnosticSample(4 * s, "ctl", 0, "ok", ""),
        DiagnosticSample(4 * s, "drv", 3, "stale", ""),
    ]
    out = diagnostic_metrics(samples, t0_ns=0)
    assert (out.warn_samples, out.error_samples, out.stale_samples) == (2, 1, 1)
    assert out.by_name["ctl"].max_level == "ERROR"
    assert out.by_name["ctl"].first_error_s == 3.0
    assert [(e.t_s, e.name, e.level) for e in out.events] == [
        (1.0, "ctl", "WARN"),
        (3.0, "ctl", "ERROR"),
        (4.0, "ctl", "OK"),
        (4.0, "drv", "STALE"),
    ]
    assert out.events_not_listed == 0
    assert diagnostic_metrics(samples, t0_ns=0, max_events=1).events_not_listed == 3


def test_align_zoh_holds_and_ages() -> None:
    src = np.array([0, 10, 20], dtype=np.int64)
    vals = np.array([[1.0], [2.0], [3.0]])
    held, valid = align_zoh(np.array([-5, 0, 15, 50], dtype=np.int64), src, vals, max_age_ns=20)
    assert valid.tolist() == [False, True, True, False]
    assert held[1:3, 0].tolist() == [1.0, 2.0]


def test_envelope_keeps_extremes_and_order() -> None:
    t = np.arange(100_000, dtype=np.float64) * 1e-3
    y = np.sin(t)
    y[54_321] = 5.0
    te, ye = envelope(t, y, max_points=1000)
    assert te.size <= 1000 + 100
    assert np.max(ye) == 5.0 and np.min(ye) == pytest.approx(-1.0, abs=1e-3)
    assert np.all(np.diff(te) >= 0)
