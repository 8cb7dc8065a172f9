"""Gait section: phase durations, strides, cadence and left/right asymmetry.

Phases are those of ``exo_msgs/GaitPhase`` (loading, mid stance, terminal stance, swing:
the phases of Perry and Burnfield, *Gait Analysis*, 2010). A heel strike is a change
from swing to a stance phase, a toe off the reverse; a stride runs from one heel strike
to the next with a toe off in between (the first one, if several). The first and the
last spell of the recording are cut by it and left out of the phase durations.
The asymmetry index is the symmetry index of Robinson, Herzog and Nigg 1987,
``100 * |L - R| / (0.5 * (L + R))`` in percent (0 is symmetric).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from itertools import pairwise
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.sections.common import FloatArray, finite
from exo_control.analysis.series import ExoBagData
from exo_core.interfaces import STANCE_PHASES, GaitPhase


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
        Strides with a toe off between successive heel strikes (the first, if several).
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
    """The ``gait`` section: gait of both feet.

    Attributes:
        sides: Side (``left``/``right``) to its figures.
        cadence_steps_per_min: Steps per minute (None without enough heel strikes).
        cadence_method: How the cadence was computed (`cadence_steps_per_min`).
        asymmetry_index_pct: Figure (``stance_time``, ``swing_time``, ``stride_time``,
            ``stance_pct``) to its left/right asymmetry index.
        asymmetry_formula: The index's formula, as metrics.json states it.
    """

    sides: dict[str, GaitSide]
    cadence_steps_per_min: float | None
    cadence_method: str
    asymmetry_index_pct: dict[str, float | None]
    asymmetry_formula: str = "100*|L-R|/(0.5*(L+R))"

    def to_dict(self) -> dict[str, Any]:
        """The ``gait`` entry of ``metrics.json``."""
        return asdict(self)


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


def gait_section(data: ExoBagData) -> GaitMetrics | None:
    """Gait figures of the bag's ``/exo/gait_phase`` sides, each sorted by stamp.

    Args:
        data: The bag.

    Returns:
        The section, or None without gait phases.
    """
    if not data.gait_phase:
        return None
    phases: dict[str, tuple[FloatArray, NDArray[np.uint8]]] = {}
    for side, series in data.gait_phase.items():
        order = np.argsort(series.stamp_ns, kind="stable")
        phases[side] = (data.rel_s(series.stamp_ns[order]), series.phase[order])
    return gait_metrics(phases)
