"""Metrics of one exoskeleton run, on numpy arrays (no rosbags, no rclpy).

The functions at the top work on plain arrays and are unit-tested with known answers;
`compute_metrics` applies them to an `ExoBagData` and returns the JSON-ready dictionary
written to ``metrics.json``. Conventions:

* Times are seconds relative to the first joint-state header stamp (``*_s``); signals use
  header stamps, loop timing uses receive stamps where that is what is measured.
* Tracking error is ``e = q_ref - q`` (Eq. 23 of the single-leg paper), the reference
  held from its last sample (zero-order hold) at each joint-state stamp, and ignored where
  the latest reference is older than ``max_reference_age_s``.
* Step segments come from ``SupervisorState.segment_index`` while the supervisor is in
  STEP_TEST; without it, from reference changes: a segment starts where the reference
  starts moving after having been still for ``reference_merge_gap_s``.
* Settling time: from the start of the segment to the first sample after which
  ``|q - q_target|`` stays within ``max(settle_band_fraction * |step|,
  settle_band_floor_rad)`` until the end of the segment; ``q_target`` is the reference at
  the end of the segment and ``step`` its distance from ``q`` at the start.
* Asymmetry index (Robinson et al. 1987): ``100 * |L - R| / (0.5 * (L + R))``, percent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from itertools import pairwise
from typing import Any, Final, NamedTuple

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.series import DiagnosticSample, ExoBagData
from exo_core import interfaces
from exo_core.interfaces import STANCE_PHASES, DiagnosticLevel, GaitPhase, Mode

FloatArray = NDArray[np.float64]
IntpArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

SCHEMA_VERSION: Final = 1

#: Range of motion of docs/CONVENTIONS.md (anatomical reading), radians.
DEFAULT_JOINT_LIMITS_RAD: Final[dict[str, tuple[float, float]]] = {
    "hip": (math.radians(-30.0), math.radians(90.0)),
    "knee": (math.radians(-120.0), 0.0),
    "ankle": (math.radians(-45.0), math.radians(30.0)),
}


@dataclass(frozen=True)
class MetricsConfig:
    """Thresholds of the metrics; each has a unit in its name.

    Attributes:
        period_s: Nominal control period (1 kHz loop).
        settle_band_fraction: Settling band as a fraction of the step (2 %).
        settle_band_floor_rad: Smallest settling band (sensor resolution).
        min_step_rad: Smaller steps are not steps (no overshoot, ``is_step`` false).
        reference_change_tol_rad: Reference differences below this are "still".
        reference_merge_gap_s: Reference changes closer than this form one transition.
        max_reference_age_s: Tracking ignores samples whose latest reference is older.
        joint_limits_rad: Joint name to (lower, upper).
        limit_margin_rad: Distance to a limit that counts as "near the limit".
        limit_hysteresis_rad: Extra distance needed to leave the near-limit state.
        tension_tol_n: Tolerance on the cable tension bounds.
        max_events: Longest event list written per kind.
    """

    period_s: float = 1e-3
    settle_band_fraction: float = 0.02
    settle_band_floor_rad: float = 1e-4
    min_step_rad: float = 1e-3
    reference_change_tol_rad: float = 1e-9
    reference_merge_gap_s: float = 0.05
    max_reference_age_s: float = 0.1
    joint_limits_rad: Mapping[str, tuple[float, float]] = field(
        default_factory=lambda: dict(DEFAULT_JOINT_LIMITS_RAD)
    )
    limit_margin_rad: float = math.radians(5.0)
    limit_hysteresis_rad: float = math.radians(0.5)
    tension_tol_n: float = 1e-6
    max_events: int = 200


def finite(value: float | np.floating[Any] | None) -> float | None:
    """Return `value` as a float, or None if it is missing or not finite (JSON-safe)."""
    if value is None:
        return None
    out = float(value)
    return out if math.isfinite(out) else None


# --------------------------------------------------------------------------- helpers


def rms(values: FloatArray, axis: int = 0) -> FloatArray:
    """Root mean square along `axis`, ignoring NaN.

    Args:
        values: Array.
        axis: Axis to reduce.

    Returns:
        RMS per remaining index (NaN where every value is NaN).
    """
    sq = np.square(np.asarray(values, dtype=np.float64))
    count = np.sum(~np.isnan(sq), axis=axis)
    total = np.nansum(sq, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.sqrt(total / count), dtype=np.float64)


def true_runs(mask: BoolArray) -> tuple[IntpArray, IntpArray]:
    """Find the runs of True in a boolean array.

    Args:
        mask: Boolean array (n,).

    Returns:
        Start indices and stop indices (exclusive) of each run.
    """
    padded = np.concatenate(([0], np.asarray(mask, dtype=np.int8), [0]))
    step = np.diff(padded)
    return np.flatnonzero(step == 1), np.flatnonzero(step == -1)


def hysteresis_mask(enter: BoolArray, leave: BoolArray) -> BoolArray:
    """State that switches on where `enter` and off where `leave` (else keeps, from off).

    Args:
        enter: Where the state turns (or stays) on; wins over `leave`.
        leave: Where the state turns off.

    Returns:
        The state per sample.
    """
    n = enter.shape[0]
    marks = np.full(n, -1, dtype=np.int8)
    marks[leave] = 0
    marks[enter] = 1
    last = np.where(marks >= 0, np.arange(n), 0)
    np.maximum.accumulate(last, out=last)
    state = marks[last]
    return np.asarray(state == 1, dtype=np.bool_)


def median_period_s(t_s: FloatArray, default_s: float) -> float:
    """Median positive sample spacing of `t_s`, or `default_s` with fewer than 2 samples."""
    if t_s.shape[0] < 2:
        return default_s
    dt = np.diff(t_s)
    dt = dt[dt > 0]
    return float(np.median(dt)) if dt.size else default_s


def sort_by_time(stamp_ns: NDArray[np.int64]) -> IntpArray | None:
    """Return a stable order that sorts `stamp_ns`, or None if it is already sorted."""
    if stamp_ns.shape[0] < 2 or bool(np.all(np.diff(stamp_ns) >= 0)):
        return None
    return np.argsort(stamp_ns, kind="stable")


def align_zoh(
    target_ns: NDArray[np.int64],
    source_ns: NDArray[np.int64],
    values: FloatArray,
    max_age_ns: int | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Hold `values` (sampled at sorted `source_ns`) at the times `target_ns`.

    Args:
        target_ns: Times to sample at.
        source_ns: Sorted sample times of `values`.
        values: Array (m, ...) of samples.
        max_age_ns: Samples older than this at a target time are invalid.

    Returns:
        The held values (n, ...) (NaN where invalid) and the validity mask.
    """
    idx = np.searchsorted(source_ns, target_ns, side="right") - 1
    valid = idx >= 0
    if max_age_ns is not None:
        age = target_ns - source_ns[np.clip(idx, 0, None)]
        valid &= age <= max_age_ns
    out = np.full((target_ns.shape[0], *values.shape[1:]), np.nan, dtype=np.float64)
    out[valid] = values[idx[valid]]
    return out, np.asarray(valid, dtype=np.bool_)


def percentiles_ms(values_s: FloatArray, qs: Sequence[float]) -> list[float | None]:
    """Percentiles of durations in seconds, in milliseconds (None for an empty array)."""
    vals = values_s[np.isfinite(values_s)]
    if vals.size == 0:
        return [None for _ in qs]
    return [finite(v * 1e3) for v in np.percentile(vals, list(qs))]


# --------------------------------------------------------------------------- tracking


@dataclass(frozen=True)
class JointTracking:
    """Tracking of one joint over the samples with a valid reference."""

    samples: int
    rms_error_rad: float | None
    rms_error_deg: float | None
    max_abs_error_rad: float | None
    max_abs_error_deg: float | None
    mean_error_rad: float | None
    final_abs_error_rad: float | None


def tracking_metrics(
    q_ref_rad: FloatArray, q_rad: FloatArray, joints: Sequence[str]
) -> dict[str, JointTracking]:
    """RMS, maximum and mean of ``e = q_ref - q`` per joint.

    Args:
        q_ref_rad: Reference (n, joints), NaN where invalid.
        q_rad: Measured positions (n, joints).
        joints: Joint names of the columns.

    Returns:
        Joint name to its tracking figures.
    """
    err = q_ref_rad - q_rad
    out: dict[str, JointTracking] = {}
    for j, name in enumerate(joints):
        e = err[:, j]
        e = e[np.isfinite(e)]
        if e.size == 0:
            out[name] = JointTracking(0, None, None, None, None, None, None)
            continue
        r = float(np.sqrt(np.mean(e * e)))
        m = float(np.max(np.abs(e)))
        out[name] = JointTracking(
            samples=int(e.size),
            rms_error_rad=finite(r),
            rms_error_deg=finite(math.degrees(r)),
            max_abs_error_rad=finite(m),
            max_abs_error_deg=finite(math.degrees(m)),
            mean_error_rad=finite(np.mean(e)),
            final_abs_error_rad=finite(abs(e[-1])),
        )
    return out


class Segment(NamedTuple):
    """Index range [start, stop) of a step segment, with what defined it."""

    start: int
    stop: int
    label: str


def reference_segments(
    t_s: FloatArray,
    q_ref_rad: FloatArray,
    change_tol_rad: float = 1e-9,
    merge_gap_s: float = 0.05,
) -> list[Segment]:
    """Split a reference into step segments where it starts to move after a still spell.

    Changes closer than `merge_gap_s` form one transition (a ramp or a blend), and a
    segment whose reference never stays still for `merge_gap_s` is dropped (walking).

    Args:
        t_s: Sorted times (n,).
        q_ref_rad: Reference (n, joints), finite.
        change_tol_rad: Differences at or below this are no change.
        merge_gap_s: Minimum still time between transitions.

    Returns:
        The segments, the first starting at sample 0.
    """
    n = t_s.shape[0]
    if n < 2:
        return []
    moving = np.any(np.abs(np.diff(q_ref_rad, axis=0)) > change_tol_rad, axis=1)
    change = np.flatnonzero(moving) + 1
    starts = [0]
    last_change_t = -math.inf
    for i in change.tolist():
        if t_s[i] - last_change_t > merge_gap_s and i > starts[-1]:
            starts.append(i)
        last_change_t = float(t_s[i])
    bounds = [*starts, n]
    segs: list[Segment] = []
    for k in range(len(starts)):
        a, b = bounds[k], bounds[k + 1]
        if b - a < 2:
            continue
        in_seg = change[(change > a) & (change < b)]
        still_from = int(in_seg[-1]) if in_seg.size else a
        if t_s[b - 1] - t_s[still_from] + 1e-12 < merge_gap_s and k < len(starts) - 1:
            continue
        segs.append(Segment(a, b, "reference_change"))
    return segs


def supervisor_segments(
    t_s: FloatArray,
    sup_t_s: FloatArray,
    mode: NDArray[np.uint8],
    segment_index: NDArray[np.int64],
    cycle: NDArray[np.int64],
    step_test_mode: int = Mode.STEP_TEST,
) -> list[Segment]:
    """Step segments from ``SupervisorState``: runs of (STEP_TEST, segment, cycle).

    Args:
        t_s: Sorted joint-state times (n,).
        sup_t_s: Sorted supervisor message times (m,).
        mode: Supervisor mode per message.
        segment_index: Segment index per message.
        cycle: Completed repetitions per message.
        step_test_mode: Value of MODE_STEP_TEST.

    Returns:
        The segments in joint-state sample indices.
    """
    if sup_t_s.shape[0] == 0:
        return []
    key = np.stack([mode.astype(np.int64), segment_index, cycle], axis=1)
    change = np.concatenate(([True], np.any(np.diff(key, axis=0) != 0, axis=1)))
    starts = np.flatnonzero(change)
    segs: list[Segment] = []
    for k, s in enumerate(starts.tolist()):
        if int(mode[s]) != step_test_mode:
            continue
        t_begin = sup_t_s[s]
        t_end = sup_t_s[starts[k + 1]] if k + 1 < starts.size else math.inf
        a = int(np.searchsorted(t_s, t_begin, side="left"))
        b = int(np.searchsorted(t_s, t_end, side="left"))
        if b - a >= 2:
            label = f"segment {int(segment_index[s])} cycle {int(cycle[s])}"
            segs.append(Segment(a, b, label))
    return segs


def settling_time_s(t_s: FloatArray, q: FloatArray, target: float, band: float) -> float | None:
    """Time from ``t_s[0]`` after which ``|q - target| <= band`` holds to the end.

    Args:
        t_s: Times of the segment (n,).
        q: Signal over the segment (n,).
        target: Final value.
        band: Half width of the band.

    Returns:
        The settling time, 0 if always inside, None if the last sample is outside.
    """
    outside = np.flatnonzero(~(np.abs(q - target) <= band))
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last >= q.shape[0] - 1:
        return None
    return float(t_s[last + 1] - t_s[0])


@dataclass(frozen=True)
class SegmentJoint:
    """One joint over one step segment."""

    target_rad: float | None
    step_rad: float | None
    is_step: bool
    end_error_rad: float | None
    end_abs_error_rad: float | None
    band_rad: float | None
    settled: bool
    settling_time_s: float | None
    overshoot_pct: float | None


@dataclass(frozen=True)
class SegmentMetrics:
    """A step segment: times relative to t0 and the per-joint figures."""

    index: int
    label: str
    start_s: float | None
    end_s: float | None
    duration_s: float | None
    samples: int
    joints: dict[str, SegmentJoint]


def segment_metrics(
    t_s: FloatArray,
    q_ref_rad: FloatArray,
    q_rad: FloatArray,
    segments: Sequence[Segment],
    joints: Sequence[str],
    cfg: MetricsConfig,
) -> list[SegmentMetrics]:
    """End error, settling time and overshoot of every joint in every segment.

    Args:
        t_s: Sorted times (n,).
        q_ref_rad: Reference (n, joints).
        q_rad: Measured positions (n, joints).
        segments: Index ranges.
        joints: Joint names of the columns.
        cfg: Thresholds.

    Returns:
        One entry per segment.
    """
    out: list[SegmentMetrics] = []
    for k, seg in enumerate(segments):
        a, b = seg.start, seg.stop
        ts = t_s[a:b]
        per: dict[str, SegmentJoint] = {}
        for j, name in enumerate(joints):
            q = q_rad[a:b, j]
            target = float(q_ref_rad[b - 1, j])
            if not (math.isfinite(target) and np.all(np.isfinite(q))):
                per[name] = SegmentJoint(None, None, False, None, None, None, False, None, None)
                continue
            step = target - float(q[0])
            band = max(cfg.settle_band_fraction * abs(step), cfg.settle_band_floor_rad)
            is_step = abs(step) >= cfg.min_step_rad
            settle = settling_time_s(ts, q, target, band)
            overshoot = None
            if is_step:
                excursion = float(np.max(np.sign(step) * (q - target)))
                overshoot = max(excursion, 0.0) / abs(step) * 100.0
            end_err = target - float(q[-1])
            per[name] = SegmentJoint(
                target_rad=finite(target),
                step_rad=finite(step),
                is_step=bool(is_step),
                end_error_rad=finite(end_err),
                end_abs_error_rad=finite(abs(end_err)),
                band_rad=finite(band),
                settled=settle is not None,
                settling_time_s=finite(settle),
                overshoot_pct=finite(overshoot),
            )
        out.append(
            SegmentMetrics(
                index=k,
                label=seg.label,
                start_s=finite(ts[0]),
                end_s=finite(ts[-1]),
                duration_s=finite(ts[-1] - ts[0]),
                samples=b - a,
                joints=per,
            )
        )
    return out


# --------------------------------------------------------------------------- torque


@dataclass(frozen=True)
class Event:
    """A run of samples where a condition held."""

    kind: str
    start_s: float | None
    end_s: float | None
    samples: int
    detail: str = ""


def events_from_mask(t_s: FloatArray, mask: BoolArray, kind: str, detail: str = "") -> list[Event]:
    """Turn the runs of True in `mask` into events.

    Args:
        t_s: Times (n,).
        mask: Condition per sample (n,).
        kind: Event kind (e.g. ``saturation``).
        detail: Extra text (joint, cable).

    Returns:
        One event per run, with the times of its first and last sample.
    """
    starts, stops = true_runs(mask)
    return [
        Event(kind, finite(t_s[a]), finite(t_s[b - 1]), int(b - a), detail)
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True)
    ]


@dataclass(frozen=True)
class JointTorque:
    """Torque figures of one joint."""

    peak_torque_nm: float | None
    rms_torque_nm: float | None
    peak_pd_torque_nm: float | None
    rms_pd_torque_nm: float | None
    peak_gravity_torque_nm: float | None
    rms_gravity_torque_nm: float | None
    mean_gravity_torque_nm: float | None
    saturation_events: int
    saturated_samples: int
    saturated_time_s: float | None
    saturated_fraction: float | None


def _peak(x: FloatArray) -> float | None:
    vals = x[np.isfinite(x)]
    return finite(np.max(np.abs(vals))) if vals.size else None


def _rms1(x: FloatArray) -> float | None:
    vals = x[np.isfinite(x)]
    return finite(np.sqrt(np.mean(vals * vals))) if vals.size else None


def torque_metrics(
    effort_nm: FloatArray,
    pd_nm: FloatArray,
    gravity_nm: FloatArray,
    saturated: BoolArray,
    joints: Sequence[str],
    period_s: float,
) -> dict[str, JointTorque]:
    """Peak and RMS of the total, PD and gravity torques, and saturation counts.

    Args:
        effort_nm: Total commanded torque (n, joints).
        pd_nm: PD part (n, joints).
        gravity_nm: Gravity part (n, joints).
        saturated: Saturation flags (n, joints).
        joints: Joint names of the columns.
        period_s: Command period, for the saturated time.

    Returns:
        Joint name to its torque figures.
    """
    n = effort_nm.shape[0]
    out: dict[str, JointTorque] = {}
    for j, name in enumerate(joints):
        sat = saturated[:, j]
        starts, _ = true_runs(sat)
        count = int(np.count_nonzero(sat))
        g = gravity_nm[:, j]
        gf = g[np.isfinite(g)]
        out[name] = JointTorque(
            peak_torque_nm=_peak(effort_nm[:, j]),
            rms_torque_nm=_rms1(effort_nm[:, j]),
            peak_pd_torque_nm=_peak(pd_nm[:, j]),
            rms_pd_torque_nm=_rms1(pd_nm[:, j]),
            peak_gravity_torque_nm=_peak(g),
            rms_gravity_torque_nm=_rms1(g),
            mean_gravity_torque_nm=finite(np.mean(gf)) if gf.size else None,
            saturation_events=int(starts.size),
            saturated_samples=count,
            saturated_time_s=finite(count * period_s),
            saturated_fraction=finite(count / n) if n else None,
        )
    return out


def status_counts(status: NDArray[np.uint8], names: Mapping[int, str]) -> dict[str, int]:
    """Count command status values by name (values without a name as ``STATUS_<n>``).

    Args:
        status: Status per command.
        names: Value to name, from the message's ``STATUS_*`` constants.

    Returns:
        Name to count, every named status included.
    """
    values, counts = np.unique(status, return_counts=True)
    out: dict[str, int] = {n: 0 for n in names.values()}
    for v, c in zip(values.tolist(), counts.tolist(), strict=True):
        out[names.get(v, f"STATUS_{v}")] = int(c)
    return out


# --------------------------------------------------------------------------- joint limits


@dataclass(frozen=True)
class JointLimit:
    """Proximity of one joint to its range-of-motion limits."""

    lower_rad: float
    upper_rad: float
    lower_deg: float
    upper_deg: float
    min_margin_rad: float | None
    min_margin_deg: float | None
    proximity_events: int
    proximity_time_s: float | None
    violation_events: int
    violation_samples: int


def joint_limit_metrics(
    t_s: FloatArray,
    q_rad: FloatArray,
    joints: Sequence[str],
    cfg: MetricsConfig,
    period_s: float,
) -> tuple[dict[str, JointLimit], list[Event]]:
    """Near-limit spells (margin with hysteresis) and limit violations per joint.

    Args:
        t_s: Times (n,).
        q_rad: Positions (n, joints).
        joints: Joint names of the columns.
        cfg: Limits, margin and hysteresis.
        period_s: Sample period, for the time near a limit.

    Returns:
        Joint name to its figures (joints without a configured limit are left out), and
        the events.
    """
    out: dict[str, JointLimit] = {}
    events: list[Event] = []
    for j, name in enumerate(joints):
        if name not in cfg.joint_limits_rad:
            continue
        lower, upper = cfg.joint_limits_rad[name]
        q = q_rad[:, j]
        ok = np.isfinite(q)
        margin = np.minimum(q - lower, upper - q)
        margin = np.where(ok, margin, np.inf)
        near = hysteresis_mask(
            margin < cfg.limit_margin_rad,
            margin > cfg.limit_margin_rad + cfg.limit_hysteresis_rad,
        )
        beyond = margin < 0.0
        near_ev = events_from_mask(t_s, near, "near_limit", name)
        viol_ev = events_from_mask(t_s, beyond, "limit_violation", name)
        events.extend(near_ev)
        events.extend(viol_ev)
        finite_margin = margin[ok]
        mmin = float(np.min(finite_margin)) if finite_margin.size else None
        out[name] = JointLimit(
            lower_rad=lower,
            upper_rad=upper,
            lower_deg=math.degrees(lower),
            upper_deg=math.degrees(upper),
            min_margin_rad=finite(mmin),
            min_margin_deg=finite(math.degrees(mmin)) if mmin is not None else None,
            proximity_events=len(near_ev),
            proximity_time_s=finite(np.count_nonzero(near) * period_s),
            violation_events=len(viol_ev),
            violation_samples=int(np.count_nonzero(beyond)),
        )
    return out, events


# --------------------------------------------------------------------------- loop timing


@dataclass(frozen=True)
class PeriodStats:
    """Spacing of successive samples against the nominal period."""

    samples: int
    mean_ms: float | None
    std_ms: float | None
    min_ms: float | None
    max_ms: float | None
    jitter_p99_ms: float | None
    jitter_max_ms: float | None
    missed_periods: int
    gaps_over_1p5_period: int
    non_increasing: int


def period_stats(stamp_ns: NDArray[np.int64], nominal_s: float) -> PeriodStats:
    """Statistics of the sample spacing, in arrival order.

    Jitter is ``|period - nominal|``. A gap longer than 1.5 periods counts once in
    ``gaps_over_1p5_period`` and ``round(gap / nominal) - 1`` times in
    ``missed_periods``; a zero or negative spacing counts in ``non_increasing``.

    Args:
        stamp_ns: Stamps in arrival order.
        nominal_s: Nominal period.

    Returns:
        The statistics (empty figures with fewer than two samples).
    """
    if stamp_ns.shape[0] < 2:
        return PeriodStats(int(stamp_ns.shape[0]), None, None, None, None, None, None, 0, 0, 0)
    dt = np.diff(stamp_ns).astype(np.float64) * 1e-9
    jitter = np.abs(dt - nominal_s)
    gaps = dt > 1.5 * nominal_s
    missed = int(np.sum(np.rint(dt[gaps] / nominal_s) - 1)) if np.any(gaps) else 0
    return PeriodStats(
        samples=int(stamp_ns.shape[0]),
        mean_ms=finite(np.mean(dt) * 1e3),
        std_ms=finite(np.std(dt) * 1e3),
        min_ms=finite(np.min(dt) * 1e3),
        max_ms=finite(np.max(dt) * 1e3),
        jitter_p99_ms=finite(np.percentile(jitter, 99) * 1e3),
        jitter_max_ms=finite(np.max(jitter) * 1e3),
        missed_periods=missed,
        gaps_over_1p5_period=int(np.count_nonzero(gaps)),
        non_increasing=int(np.count_nonzero(dt <= 0)),
    )


class LatencyResult(NamedTuple):
    """State-to-command latency per command (seconds) and how it was measured."""

    latency_s: FloatArray
    method: str
    unmatched_commands: int


def command_latency(
    cmd_receive_ns: NDArray[np.int64],
    cmd_state_stamp_ns: NDArray[np.int64],
    js_stamp_ns: NDArray[np.int64],
    js_receive_ns: NDArray[np.int64],
) -> LatencyResult:
    """Latency from the joint state a command was computed from to the command's arrival.

    ``state_stamp_to_command_receive``: command receive time minus its ``state_stamp``,
    when both clocks agree (median within [-1 ms, 1 s]). Otherwise (simulated stamps,
    wall-clock recorder) ``state_receive_to_command_receive``: command receive time minus
    the receive time of the joint state with that stamp, both on the recorder's clock.

    Args:
        cmd_receive_ns: Command receive stamps.
        cmd_state_stamp_ns: ``state_stamp`` of each command.
        js_stamp_ns: Joint-state header stamps.
        js_receive_ns: Joint-state receive stamps.

    Returns:
        The latencies, the method and how many commands matched no joint state.
    """
    direct = (cmd_receive_ns - cmd_state_stamp_ns).astype(np.float64) * 1e-9
    order = np.argsort(js_stamp_ns, kind="stable")
    stamps = js_stamp_ns[order]
    pos = np.clip(np.searchsorted(stamps, cmd_state_stamp_ns), 0, max(stamps.shape[0] - 1, 0))
    matched = (
        stamps[pos] == cmd_state_stamp_ns
        if stamps.size
        else np.zeros(cmd_state_stamp_ns.shape, dtype=np.bool_)
    )
    unmatched = int(np.count_nonzero(~matched))
    if direct.size and -1e-3 <= float(np.median(direct)) <= 1.0:
        return LatencyResult(direct, "state_stamp_to_command_receive", unmatched)
    lat = np.full(cmd_receive_ns.shape, np.nan, dtype=np.float64)
    if stamps.size:
        recv = js_receive_ns[order][pos]
        lat[matched] = (cmd_receive_ns[matched] - recv[matched]).astype(np.float64) * 1e-9
    return LatencyResult(lat, "state_receive_to_command_receive", unmatched)


@dataclass(frozen=True)
class CommandTiming:
    """Timing of the torque commands against the joint states they answer."""

    commands: int
    late_commands: int
    late_command_fraction: float | None
    command_delay_p50_ms: float | None
    command_delay_p99_ms: float | None
    command_delay_max_ms: float | None
    unanswered_states: int
    unmatched_commands: int
    latency_method: str
    latency_samples: int
    latency_mean_ms: float | None
    latency_p50_ms: float | None
    latency_p90_ms: float | None
    latency_p99_ms: float | None
    latency_p999_ms: float | None
    latency_max_ms: float | None
    latency_over_period: int


def command_timing(
    cmd_stamp_ns: NDArray[np.int64],
    cmd_receive_ns: NDArray[np.int64],
    cmd_state_stamp_ns: NDArray[np.int64],
    js_stamp_ns: NDArray[np.int64],
    js_receive_ns: NDArray[np.int64],
    period_s: float,
) -> tuple[CommandTiming, FloatArray]:
    """Late commands, unanswered states and state-to-command latency.

    A command is late when its header stamp is more than one period after its
    ``state_stamp``. A joint state is unanswered when no command carries its stamp
    (counted from the first command on).

    Args:
        cmd_stamp_ns: Command header stamps.
        cmd_receive_ns: Command receive stamps.
        cmd_state_stamp_ns: Command ``state_stamp``.
        js_stamp_ns: Joint-state header stamps.
        js_receive_ns: Joint-state receive stamps.
        period_s: Nominal period.

    Returns:
        The figures and the latency per command (seconds, NaN where unknown).
    """
    delay = (cmd_stamp_ns - cmd_state_stamp_ns).astype(np.float64) * 1e-9
    late = int(np.count_nonzero(delay > period_s + 1e-9))
    lat = command_latency(cmd_receive_ns, cmd_state_stamp_ns, js_stamp_ns, js_receive_ns)
    answered_by = np.sort(cmd_state_stamp_ns, kind="stable")  # near-linear when sorted
    if answered_by.size:
        hit = np.clip(np.searchsorted(answered_by, js_stamp_ns), 0, answered_by.size - 1)
        answered = answered_by[hit] == js_stamp_ns
    else:
        answered = np.zeros(js_stamp_ns.shape, dtype=np.bool_)
    first = int(cmd_state_stamp_ns.min()) if cmd_state_stamp_ns.size else 0
    considered = js_stamp_ns >= first if cmd_state_stamp_ns.size else np.zeros_like(answered)
    unanswered = int(np.count_nonzero(considered & ~answered))
    dp = percentiles_ms(delay, (50, 99, 100))
    lp = percentiles_ms(lat.latency_s, (50, 90, 99, 99.9, 100))
    vals = lat.latency_s[np.isfinite(lat.latency_s)]
    n = int(cmd_stamp_ns.shape[0])
    timing = CommandTiming(
        commands=n,
        late_commands=late,
        late_command_fraction=finite(late / n) if n else None,
        command_delay_p50_ms=dp[0],
        command_delay_p99_ms=dp[1],
        command_delay_max_ms=dp[2],
        unanswered_states=unanswered,
        unmatched_commands=lat.unmatched_commands,
        latency_method=lat.method,
        latency_samples=int(vals.size),
        latency_mean_ms=finite(np.mean(vals) * 1e3) if vals.size else None,
        latency_p50_ms=lp[0],
        latency_p90_ms=lp[1],
        latency_p99_ms=lp[2],
        latency_p999_ms=lp[3],
        latency_max_ms=lp[4],
        latency_over_period=int(np.count_nonzero(vals > period_s)),
    )
    return timing, lat.latency_s


# --------------------------------------------------------------------------- gait


class PhaseRun(NamedTuple):
    """A spell of one gait phase: [start_s, end_s); incomplete if cut by the recording."""

    phase: int
    start_s: float
    end_s: float
    complete: bool


def phase_runs(t_s: FloatArray, phase: NDArray[np.uint8]) -> list[PhaseRun]:
    """Group successive samples of equal phase into runs.

    The first run (its start precedes the recording) and the last (its end follows it)
    are incomplete.

    Args:
        t_s: Sorted times (n,).
        phase: Phase per sample (n,).

    Returns:
        The runs in time order; a run ends where the next begins.
    """
    n = t_s.shape[0]
    if n == 0:
        return []
    starts = np.concatenate(([0], np.flatnonzero(np.diff(phase.astype(np.int16)) != 0) + 1))
    runs: list[PhaseRun] = []
    for k, a in enumerate(starts.tolist()):
        last = k == starts.size - 1
        end = float(t_s[-1]) if last else float(t_s[starts[k + 1]])
        runs.append(PhaseRun(int(phase[a]), float(t_s[a]), end, k > 0 and not last))
    return runs


class Stride(NamedTuple):
    """Heel strike, toe off and next heel strike of one foot (seconds)."""

    heel_strike_s: float
    toe_off_s: float
    next_heel_strike_s: float

    @property
    def stride_s(self) -> float:
        """Stride time."""
        return self.next_heel_strike_s - self.heel_strike_s

    @property
    def stance_s(self) -> float:
        """Stance time."""
        return self.toe_off_s - self.heel_strike_s

    @property
    def swing_s(self) -> float:
        """Swing time."""
        return self.next_heel_strike_s - self.toe_off_s


def gait_events(runs: Sequence[PhaseRun]) -> tuple[list[float], list[float]]:
    """Heel strikes (swing to stance) and toe offs (stance to swing) from phase runs."""
    strikes: list[float] = []
    offs: list[float] = []
    for prev, cur in pairwise(runs):
        if prev.phase == GaitPhase.SWING and cur.phase in STANCE_PHASES:
            strikes.append(cur.start_s)
        elif prev.phase in STANCE_PHASES and cur.phase == GaitPhase.SWING:
            offs.append(cur.start_s)
    return strikes, offs


def strides_from_events(strikes: Sequence[float], toe_offs: Sequence[float]) -> list[Stride]:
    """Complete strides: a heel strike, a toe off, and the next heel strike.

    Args:
        strikes: Sorted heel-strike times.
        toe_offs: Sorted toe-off times.

    Returns:
        Strides with exactly one toe off between successive heel strikes (the first).
    """
    offs = np.asarray(toe_offs, dtype=np.float64)
    out: list[Stride] = []
    for hs, nxt in pairwise(strikes):
        inside = offs[(offs > hs) & (offs < nxt)]
        if inside.size:
            out.append(Stride(hs, float(inside[0]), nxt))
    return out


def asymmetry_index_pct(left: float | None, right: float | None) -> float | None:
    """Symmetry index ``100 * |L - R| / (0.5 * (L + R))`` (0 is symmetric).

    Args:
        left: Left-side value.
        right: Right-side value.

    Returns:
        The index in percent, None if a value is missing or their mean is 0.
    """
    if left is None or right is None:
        return None
    mean = 0.5 * (left + right)
    if mean == 0:
        return None
    return abs(left - right) / abs(mean) * 100.0


def cadence_steps_per_min(
    strikes_by_side: Mapping[str, Sequence[float]],
) -> tuple[float | None, str]:
    """Cadence from heel strikes.

    With strikes of both feet: steps (all strikes, merged) per minute over their span.
    With one foot only: two steps per mean stride.

    Args:
        strikes_by_side: Side to its sorted heel-strike times.

    Returns:
        Cadence in steps per minute (None without enough strikes) and the method.
    """
    sides = {k: v for k, v in strikes_by_side.items() if len(v) > 0}
    if len(sides) >= 2:
        merged = np.sort(np.concatenate([np.asarray(v, dtype=np.float64) for v in sides.values()]))
        span = float(merged[-1] - merged[0])
        if merged.size >= 2 and span > 0:
            return (merged.size - 1) / span * 60.0, "all_heel_strikes_over_span"
    for v in sides.values():
        if len(v) >= 2:
            stride = float(np.mean(np.diff(np.asarray(v, dtype=np.float64))))
            if stride > 0:
                return 2.0 * 60.0 / stride, "two_steps_per_mean_stride"
    return None, "not_enough_heel_strikes"


@dataclass(frozen=True)
class PhaseDuration:
    """Complete spells of one phase."""

    count: int
    mean_s: float | None
    std_s: float | None


@dataclass(frozen=True)
class GaitSide:
    """Gait figures of one foot."""

    samples: int
    heel_strikes: int
    strides: int
    stride_time_mean_s: float | None
    stride_time_std_s: float | None
    stance_time_mean_s: float | None
    swing_time_mean_s: float | None
    stance_swing_ratio: float | None
    stance_pct: float | None
    phase_durations_s: dict[str, PhaseDuration]


def gait_side_metrics(t_s: FloatArray, phase: NDArray[np.uint8]) -> tuple[GaitSide, list[float]]:
    """Phase durations and stride figures of one foot.

    Args:
        t_s: Sorted times (n,).
        phase: Phase per sample (`GaitPhase` values).

    Returns:
        The figures and the heel-strike times.
    """
    runs = phase_runs(t_s, phase)
    strikes, offs = gait_events(runs)
    strides = strides_from_events(strikes, offs)
    durations: dict[str, PhaseDuration] = {}
    for pid in GaitPhase:
        if pid == GaitPhase.UNKNOWN:
            continue
        d = np.asarray([r.end_s - r.start_s for r in runs if r.phase == pid and r.complete])
        durations[pid.name] = PhaseDuration(
            int(d.size),
            finite(np.mean(d)) if d.size else None,
            finite(np.std(d)) if d.size else None,
        )
    st = np.asarray([s.stride_s for s in strides])
    stance = np.asarray([s.stance_s for s in strides])
    swing = np.asarray([s.swing_s for s in strides])
    stance_m = finite(np.mean(stance)) if stance.size else None
    swing_m = finite(np.mean(swing)) if swing.size else None
    side = GaitSide(
        samples=int(t_s.shape[0]),
        heel_strikes=len(strikes),
        strides=len(strides),
        stride_time_mean_s=finite(np.mean(st)) if st.size else None,
        stride_time_std_s=finite(np.std(st)) if st.size else None,
        stance_time_mean_s=stance_m,
        swing_time_mean_s=swing_m,
        stance_swing_ratio=(
            finite(stance_m / swing_m) if stance_m is not None and swing_m else None
        ),
        stance_pct=finite(np.mean(stance / st) * 100.0) if st.size else None,
        phase_durations_s=durations,
    )
    return side, strikes


@dataclass(frozen=True)
class GaitMetrics:
    """Gait of both feet."""

    sides: dict[str, GaitSide]
    cadence_steps_per_min: float | None
    cadence_method: str
    asymmetry_index_pct: dict[str, float | None]
    asymmetry_formula: str = "100*|L-R|/(0.5*(L+R))"


def gait_metrics(phases: Mapping[str, tuple[FloatArray, NDArray[np.uint8]]]) -> GaitMetrics:
    """Gait figures per side, cadence and left/right asymmetry.

    Args:
        phases: Side (``left``/``right``) to (sorted times, phase per sample).

    Returns:
        The figures.
    """
    sides: dict[str, GaitSide] = {}
    strikes: dict[str, list[float]] = {}
    for name, (t_s, phase) in phases.items():
        sides[name], strikes[name] = gait_side_metrics(t_s, phase)
    cadence, method = cadence_steps_per_min(strikes)
    left, right = sides.get("left"), sides.get("right")
    asym: dict[str, float | None] = {}
    for key in ("stance_time_mean_s", "swing_time_mean_s", "stride_time_mean_s", "stance_pct"):
        lv = getattr(left, key) if left else None
        rv = getattr(right, key) if right else None
        asym[key.removesuffix("_mean_s").removesuffix("_s")] = finite(asymmetry_index_pct(lv, rv))
    return GaitMetrics(sides, finite(cadence), method, asym)


# --------------------------------------------------------------------------- cables


@dataclass(frozen=True)
class CableFigures:
    """Tension figures of one cable."""

    min_tension_n: float | None
    max_tension_n: float | None
    mean_tension_n: float | None
    min_margin_n: float | None
    below_min_samples: int
    above_max_samples: int
    violation_events: int


@dataclass(frozen=True)
class CableMetrics:
    """Cable tensions against their bounds, and the allocation residual."""

    samples: int
    tension_min_n: float | None
    tension_max_n: float | None
    cables: dict[str, CableFigures]
    violation_samples: int
    infeasible_samples: int
    infeasible_events: int
    residual_norm_max_nm: float | None
    residual_norm_mean_nm: float | None
    residual_norm_rms_nm: float | None
    torque_error_max_nm: dict[str, float | None]


def cable_metrics(
    t_s: FloatArray,
    tension_n: FloatArray,
    lower_n: FloatArray,
    upper_n: FloatArray,
    residual_nm: FloatArray,
    feasible: BoolArray,
    cables: Sequence[str],
    torque_desired_nm: FloatArray,
    torque_achieved_nm: FloatArray,
    joints: Sequence[str],
    tol_n: float = 1e-6,
) -> tuple[CableMetrics, list[Event]]:
    """Bounds, violations and residuals of the cable allocation.

    Args:
        t_s: Times (n,).
        tension_n: Tensions (n, cables).
        lower_n: Lower bound per sample (n,).
        upper_n: Upper bound per sample (n,).
        residual_nm: ``residual_norm`` per sample (n,).
        feasible: ``feasible`` per sample (n,).
        cables: Cable names of the columns.
        torque_desired_nm: Desired joint torques (n, joints).
        torque_achieved_nm: Achieved joint torques (n, joints).
        joints: Joint names of those columns.
        tol_n: Tolerance on the bounds.

    Returns:
        The figures and the violation / infeasibility events.
    """
    events: list[Event] = []
    per: dict[str, CableFigures] = {}
    any_viol = np.zeros(t_s.shape[0], dtype=np.bool_)
    for c, name in enumerate(cables):
        f = tension_n[:, c]
        ok = np.isfinite(f)
        below = ok & (f < lower_n - tol_n)
        above = ok & (f > upper_n + tol_n)
        viol = below | above
        any_viol |= viol
        ev = events_from_mask(t_s, viol, "tension_violation", name)
        events.extend(ev)
        margin = np.minimum(f - lower_n, upper_n - f)[ok]
        fv = f[ok]
        per[name] = CableFigures(
            min_tension_n=finite(np.min(fv)) if fv.size else None,
            max_tension_n=finite(np.max(fv)) if fv.size else None,
            mean_tension_n=finite(np.mean(fv)) if fv.size else None,
            min_margin_n=finite(np.min(margin)) if margin.size else None,
            below_min_samples=int(np.count_nonzero(below)),
            above_max_samples=int(np.count_nonzero(above)),
            violation_events=len(ev),
        )
    infeasible = ~feasible
    inf_ev = events_from_mask(t_s, infeasible, "allocation_infeasible")
    events.extend(inf_ev)
    res = residual_nm[np.isfinite(residual_nm)]
    err = np.abs(torque_desired_nm - torque_achieved_nm)
    terr: dict[str, float | None] = {}
    for j, name in enumerate(joints):
        col = err[:, j]
        col = col[np.isfinite(col)]
        terr[name] = finite(np.max(col)) if col.size else None
    lo = lower_n[np.isfinite(lower_n)]
    hi = upper_n[np.isfinite(upper_n)]
    figures = CableMetrics(
        samples=int(t_s.shape[0]),
        tension_min_n=finite(np.min(lo)) if lo.size else None,
        tension_max_n=finite(np.max(hi)) if hi.size else None,
        cables=per,
        violation_samples=int(np.count_nonzero(any_viol)),
        infeasible_samples=int(np.count_nonzero(infeasible)),
        infeasible_events=len(inf_ev),
        residual_norm_max_nm=finite(np.max(res)) if res.size else None,
        residual_norm_mean_nm=finite(np.mean(res)) if res.size else None,
        residual_norm_rms_nm=finite(np.sqrt(np.mean(res * res))) if res.size else None,
        torque_error_max_nm=terr,
    )
    return figures, events


# --------------------------------------------------------------------------- faults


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
    """Supervisor modes over time and fault spells."""

    fault_count: int
    fault_time_s: float | None
    fault_periods: list[FaultPeriod]
    mode_time_s: dict[str, float | None]
    mode_changes: list[ModeChange]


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
    """``/diagnostics`` over time."""

    samples: int
    warn_samples: int
    error_samples: int
    stale_samples: int
    by_name: dict[str, DiagnosticName]
    events: list[DiagnosticEvent]


def _level_name(level: int) -> str:
    known = DiagnosticLevel._value2member_map_
    return DiagnosticLevel(level).name if level in known else f"LEVEL_{level}"


def diagnostic_metrics(
    samples: Sequence[DiagnosticSample], t0_ns: int, max_events: int = 200
) -> tuple[DiagnosticMetrics, int]:
    """Count WARN/ERROR/STALE samples per status name and list their changes.

    Args:
        samples: Status entries in time order.
        t0_ns: Time origin.
        max_events: Longest event list kept.

    Returns:
        The figures and the number of events left out of the list.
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
    dropped = max(0, len(events) - max_events)
    all_levels = [s.level for s in samples]
    return (
        DiagnosticMetrics(
            samples=len(samples),
            warn_samples=sum(1 for v in all_levels if v == DiagnosticLevel.WARN),
            error_samples=sum(1 for v in all_levels if v == DiagnosticLevel.ERROR),
            stale_samples=sum(1 for v in all_levels if v == DiagnosticLevel.STALE),
            by_name=names,
            events=events[:max_events],
        ),
        dropped,
    )


# --------------------------------------------------------------------------- whole bag


class TrackingArrays(NamedTuple):
    """Joint states and the held reference on the joint-state time base (sorted)."""

    t_s: FloatArray
    q_rad: FloatArray
    q_ref_rad: FloatArray
    valid: BoolArray
    joints: tuple[str, ...]


def tracking_arrays(data: ExoBagData, cfg: MetricsConfig) -> TrackingArrays | None:
    """Hold the reference at each joint-state stamp, for the joints both topics share.

    Args:
        data: The bag.
        cfg: ``max_reference_age_s``.

    Returns:
        The arrays, or None without a reference sharing a joint with the states.
    """
    js, ref = data.joint_states, data.joint_reference
    if ref is None:
        return None
    joints = tuple(j for j in js.joint_names if j in ref.joint_names)
    if not joints:
        return None
    order = sort_by_time(js.stamp_ns)
    stamp = js.stamp_ns if order is None else js.stamp_ns[order]
    q_all = js.position_rad if order is None else js.position_rad[order]
    q = q_all[:, [js.joint_names.index(j) for j in joints]]
    rorder = sort_by_time(ref.stamp_ns)
    rstamp = ref.stamp_ns if rorder is None else ref.stamp_ns[rorder]
    rpos = ref.position_rad if rorder is None else ref.position_rad[rorder]
    rpos = rpos[:, [ref.joint_names.index(j) for j in joints]]
    held, valid = align_zoh(stamp, rstamp, rpos, int(cfg.max_reference_age_s * 1e9))
    # A reference without names ("no reference", IDLE/FAULT) holds NaN: not tracked.
    valid &= np.all(np.isfinite(held), axis=1)
    return TrackingArrays(data.rel_s(stamp), q, held, valid, joints)


def _events_json(events: Sequence[Event], limit: int) -> dict[str, Any]:
    return {
        "count": len(events),
        "listed": min(len(events), limit),
        "events": [asdict(e) for e in events[:limit]],
    }


def compute_metrics(data: ExoBagData, cfg: MetricsConfig | None = None) -> dict[str, Any]:
    """Compute every section whose topics are present.

    Args:
        data: The bag.
        cfg: Thresholds (defaults of `MetricsConfig`).

    Returns:
        The ``metrics.json`` dictionary: ``schema_version``, ``bag``, ``topics``,
        ``config``, ``skipped`` (section to reason) and one key per computed section.
    """
    cfg = cfg if cfg is not None else MetricsConfig()
    js = data.joint_states
    order = sort_by_time(js.stamp_ns)
    stamp = js.stamp_ns if order is None else js.stamp_ns[order]
    t_js = data.rel_s(stamp)
    q_js = js.position_rad if order is None else js.position_rad[order]
    period = median_period_s(t_js, cfg.period_s)
    end_s = float(t_js[-1]) if t_js.size else 0.0
    out: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "bag": {
            **asdict(data.info),
            "t0_s": data.t0_ns * 1e-9,
            "joint_states_samples": int(stamp.shape[0]),
            "joint_states_duration_s": finite(end_s - float(t_js[0])) if t_js.size else 0.0,
            "joint_states_rate_hz": finite(1.0 / period) if period > 0 else None,
            "joint_names": list(js.joint_names),
            "has_clock": interfaces.CLOCK in data.info.topic_types,
        },
        "topics": dict(data.topics),
        "config": _config_json(cfg),
    }
    skipped: dict[str, str] = {}

    def skip(section: str, role: str) -> None:
        skipped[section] = data.absent.get(role, f"{role} not available")

    track = tracking_arrays(data, cfg)
    if track is None:
        skip("tracking", "joint_reference")
        skip("segments", "joint_reference")
    else:
        ok = track.valid
        per_joint = tracking_metrics(track.q_ref_rad[ok], track.q_rad[ok], track.joints)
        out["tracking"] = {
            "valid_samples": int(np.count_nonzero(ok)),
            "error_definition": "q_ref - q",
            "joints": {k: asdict(v) for k, v in per_joint.items()},
        }
        t_ok, qr_ok, q_ok = track.t_s[ok], track.q_ref_rad[ok], track.q_rad[ok]
        source = "reference_changes"
        segs: list[Segment] = []
        sup = data.supervisor
        step_mode = sup.mode_value("STEP_TEST") if sup is not None else -1
        if sup is not None and np.any(sup.mode == step_mode):
            sorder = np.argsort(sup.stamp_ns, kind="stable")
            segs = supervisor_segments(
                t_ok,
                data.rel_s(sup.stamp_ns[sorder]),
                sup.mode[sorder],
                sup.segment_index[sorder],
                sup.cycle[sorder],
                step_mode,
            )
            source = "supervisor_segment_index"
        if not segs:
            source = "reference_changes"
            segs = reference_segments(
                t_ok, qr_ok, cfg.reference_change_tol_rad, cfg.reference_merge_gap_s
            )
        seg_m = segment_metrics(t_ok, qr_ok, q_ok, segs, track.joints, cfg)
        out["segments"] = {
            "source": source,
            "count": len(seg_m),
            "settling_rule": (
                f"|q - q_target| <= max({cfg.settle_band_fraction:g}*|step|, "
                f"{cfg.settle_band_floor_rad:g} rad) until the segment ends"
            ),
            "segments": [asdict(s) for s in seg_m],
        }

    cmd = data.torque_command
    if cmd is None:
        skip("torque", "joint_torque_command")
    else:
        corder = sort_by_time(cmd.stamp_ns)

        def c(a: NDArray[Any]) -> NDArray[Any]:
            return a if corder is None else a[corder]

        t_cmd = data.rel_s(c(cmd.stamp_ns))
        cperiod = median_period_s(t_cmd, cfg.period_s)
        sat = c(cmd.saturated)
        tq = torque_metrics(
            c(cmd.effort_nm),
            c(cmd.effort_pd_nm),
            c(cmd.effort_gravity_nm),
            sat,
            cmd.joint_names,
            cperiod,
        )
        sat_events = [
            e
            for j, name in enumerate(cmd.joint_names)
            for e in events_from_mask(t_cmd, sat[:, j], "saturation", name)
        ]
        status = c(cmd.status)
        nominal = cmd.nominal_status
        status_events = events_from_mask(t_cmd, status != nominal, "status_not_nominal")
        out["torque"] = {
            "samples": int(t_cmd.shape[0]),
            "joints": {k: asdict(v) for k, v in tq.items()},
            "saturation_events_total": len(sat_events),
            "saturation": _events_json(sat_events, cfg.max_events),
            "status_counts": status_counts(status, cmd.status_names),
            "status_nominal": cmd.status_names.get(nominal, str(nominal)),
            "status_not_nominal": _events_json(status_events, cfg.max_events),
        }

    limits, limit_events = joint_limit_metrics(t_js, q_js, js.joint_names, cfg, period)
    out["joint_limits"] = {
        "margin_rad": cfg.limit_margin_rad,
        "margin_deg": math.degrees(cfg.limit_margin_rad),
        "hysteresis_rad": cfg.limit_hysteresis_rad,
        "joints": {k: asdict(v) for k, v in limits.items()},
        **_events_json(limit_events, cfg.max_events),
    }

    recv_order = np.argsort(js.receive_ns, kind="stable")
    stamp_period = period_stats(js.stamp_ns[recv_order], cfg.period_s)
    receive_period = period_stats(js.receive_ns[recv_order], cfg.period_s)
    recv_span = float(js.receive_ns.max() - js.receive_ns.min()) if js.receive_ns.size else 0.0
    stamp_span = float(js.stamp_ns.max() - js.stamp_ns.min()) if js.stamp_ns.size else 0.0
    loop: dict[str, Any] = {
        "nominal_period_ms": cfg.period_s * 1e3,
        # Stamp time over receive time: below 1 when a lockstep simulation runs slower than
        # real time, in which case the receive periods measure the simulation, not the loop.
        "real_time_factor": finite(stamp_span / recv_span) if recv_span > 0 else None,
        "joint_states_stamp_period": asdict(stamp_period),
        "joint_states_receive_period": asdict(receive_period),
    }
    if cmd is not None:
        timing, _ = command_timing(
            cmd.stamp_ns,
            cmd.receive_ns,
            cmd.state_stamp_ns,
            js.stamp_ns,
            js.receive_ns,
            cfg.period_s,
        )
        loop.update(asdict(timing))
    else:
        loop["commands"] = 0
        loop["command_timing_skipped"] = data.absent.get("joint_torque_command", "absent")
    out["loop_timing"] = loop

    if data.gait_phase:
        phases: dict[str, tuple[FloatArray, NDArray[np.uint8]]] = {}
        for side, series in data.gait_phase.items():
            gorder = np.argsort(series.stamp_ns, kind="stable")
            phases[side] = (data.rel_s(series.stamp_ns[gorder]), series.phase[gorder])
        out["gait"] = asdict(gait_metrics(phases))
    else:
        skip("gait", "gait_phase")

    ct = data.cable_tensions
    if ct is None:
        skip("cables", "cable_tensions")
    else:
        korder = np.argsort(ct.stamp_ns, kind="stable")
        figures, cable_events = cable_metrics(
            data.rel_s(ct.stamp_ns[korder]),
            ct.tension_n[korder],
            ct.tension_min_n[korder],
            ct.tension_max_n[korder],
            ct.residual_norm_nm[korder],
            ct.feasible[korder],
            ct.cable_names,
            ct.torque_desired_nm[korder],
            ct.torque_achieved_nm[korder],
            ct.joint_names,
            cfg.tension_tol_n,
        )
        out["cables"] = {**asdict(figures), **_events_json(cable_events, cfg.max_events)}

    if data.footplates:
        plates: dict[str, Any] = {}
        for side, fp in data.footplates.items():
            total = np.nansum(fp.force_n, axis=1)
            plates[side] = {
                "samples": int(total.shape[0]),
                "peak_total_force_n": finite(np.max(total)) if total.size else None,
                "mean_total_force_n": finite(np.mean(total)) if total.size else None,
            }
        out["footplates"] = plates
    else:
        skip("footplates", "footplate_left")
        if "footplate_right" in data.absent:
            skipped["footplates"] = (
                f"{data.absent.get('footplate_left', '')}; {data.absent['footplate_right']}"
            )

    if data.supervisor is None:
        skip("faults", "supervisor_state")
    else:
        sup = data.supervisor
        sorder = np.argsort(sup.stamp_ns, kind="stable")
        reasons = [sup.fault_reason[i] for i in sorder.tolist()]
        fm = fault_metrics(
            data.rel_s(sup.stamp_ns[sorder]), sup.mode[sorder], reasons, end_s, sup.mode_names
        )
        out["faults"] = asdict(fm)

    if data.diagnostics is None:
        skip("diagnostics", "diagnostics")
    else:
        dm, dropped = diagnostic_metrics(data.diagnostics.samples, data.t0_ns, cfg.max_events)
        out["diagnostics"] = {**asdict(dm), "events_not_listed": dropped}

    out["skipped"] = skipped
    return out


def _config_json(cfg: MetricsConfig) -> dict[str, Any]:
    raw = asdict(cfg)
    raw["joint_limits_rad"] = {k: list(v) for k, v in cfg.joint_limits_rad.items()}
    return raw
