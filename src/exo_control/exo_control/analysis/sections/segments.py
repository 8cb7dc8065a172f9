"""Step-segments section: end error, settling time and overshoot of each step.

The step responses are those of the step test of Sarajchi and Sirlantzis 2023
(Figure 13). Rules:

* Segments come from ``SupervisorState.segment_index`` while the supervisor is in
  STEP_TEST (one segment per run of equal mode, segment and cycle); without it, from
  reference changes: a segment starts where the reference starts moving after having
  been still for ``reference_merge_gap_s``.
* Settling time: from the start of the segment to the first sample after which
  ``|q - q_target|`` stays within ``max(settle_band_fraction * |step|,
  settle_band_floor_rad)`` until the end of the segment; ``q_target`` is the reference
  at the end of the segment and ``step`` its distance from ``q`` at the start.
* Overshoot: the largest excursion beyond the target in the direction of the step, in
  percent of the step; only for steps of at least ``min_step_rad``.

Only joint states with a valid reference take part (`tracking.TrackingArrays.valid`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import FloatArray, finite
from exo_control.analysis.sections.tracking import TrackingArrays
from exo_control.analysis.series import ExoBagData
from exo_core.interfaces import Mode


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
    """One joint over one step segment (all None when its samples are not finite)."""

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


class SegmentSource(Enum):
    """Where the segment boundaries came from (its value is what metrics.json says)."""

    SUPERVISOR = "supervisor_segment_index"
    REFERENCE_CHANGES = "reference_changes"


@dataclass(frozen=True)
class SegmentsSection:
    """The ``segments`` section.

    Attributes:
        source: Where the boundaries came from.
        settling_rule: The settling rule with its thresholds, in words.
        segments: The segments in time order.
    """

    source: SegmentSource
    settling_rule: str
    segments: tuple[SegmentMetrics, ...]

    @property
    def count(self) -> int:
        """Number of segments."""
        return len(self.segments)

    @property
    def unsettled_steps(self) -> int:
        """Joints that made a step (``is_step``) and did not settle, over all segments."""
        return sum(
            1 for s in self.segments for v in s.joints.values() if v.is_step and not v.settled
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``segments`` entry of ``metrics.json``."""
        return {
            "source": self.source.value,
            "count": self.count,
            "settling_rule": self.settling_rule,
            "segments": [asdict(s) for s in self.segments],
        }


def settling_rule(cfg: MetricsConfig) -> str:
    """The settling rule of `cfg` in words."""
    return (
        f"|q - q_target| <= max({cfg.settle_band_fraction:g}*|step|, "
        f"{cfg.settle_band_floor_rad:g} rad) until the segment ends"
    )


def segments_section(
    data: ExoBagData, track: TrackingArrays, cfg: MetricsConfig
) -> SegmentsSection:
    """Segment the tracked samples (supervisor first, reference changes otherwise).

    Args:
        data: The bag (its ``SupervisorState``, if any).
        track: Joint states and held reference.
        cfg: Thresholds.

    Returns:
        The section.
    """
    ok = track.valid
    t_ok, qr_ok, q_ok = track.t_s[ok], track.q_ref_rad[ok], track.q_rad[ok]
    segs: list[Segment] = []
    source = SegmentSource.REFERENCE_CHANGES
    sup = data.supervisor
    if sup is not None:
        step_mode = sup.mode_value("STEP_TEST")
        if np.any(sup.mode == step_mode):
            order = np.argsort(sup.stamp_ns, kind="stable")
            segs = supervisor_segments(
                t_ok,
                data.rel_s(sup.stamp_ns[order]),
                sup.mode[order],
                sup.segment_index[order],
                sup.cycle[order],
                step_mode,
            )
            source = SegmentSource.SUPERVISOR
    if not segs:
        source = SegmentSource.REFERENCE_CHANGES
        segs = reference_segments(
            t_ok, qr_ok, cfg.reference_change_tol_rad, cfg.reference_merge_gap_s
        )
    figures = segment_metrics(t_ok, qr_ok, q_ok, segs, track.joints, cfg)
    return SegmentsSection(source, settling_rule(cfg), tuple(figures))
