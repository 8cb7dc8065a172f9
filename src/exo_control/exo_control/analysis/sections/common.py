"""Array helpers and event records shared by the sections (numpy only).

Invariants: the helpers never modify their inputs; `finite` is the one place where a
figure becomes None (missing or not finite), and `to_json` the one place where a result
tree becomes plain JSON data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntpArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def finite(value: float | np.floating[Any] | None) -> float | None:
    """Return `value` as a float, or None if it is missing or not finite (JSON-safe)."""
    if value is None:
        return None
    out = float(value)
    return out if math.isfinite(out) else None


def to_json(value: Any) -> Any:
    """Make a metrics tree JSON-safe: numpy scalars to Python, non-finite floats to None.

    Args:
        value: Nested dicts, lists, tuples, numbers, strings, enums, paths.

    Returns:
        The same tree with only JSON types (tuples become lists, enums their value).
    """
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return [to_json(v) for v in value.tolist()]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, Enum):
        return to_json(value.value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        out = float(value)
        return out if math.isfinite(out) else None
    if isinstance(value, Path):
        return str(value)
    return value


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


@dataclass(frozen=True)
class Event:
    """A run of samples where a condition held.

    Attributes:
        kind: What held (``saturation``, ``near_limit``, ``tension_violation``...).
        start_s: Time of the run's first sample.
        end_s: Time of the run's last sample.
        samples: Length of the run.
        detail: The joint or cable concerned, if any.
    """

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
class EventLog:
    """How many events occurred, and the first of them (at most ``max_events``).

    Attributes:
        total: Number of events, listed or not.
        events: The first events, in the order they were found.
    """

    total: int
    events: tuple[Event, ...]

    @classmethod
    def first(cls, events: Sequence[Event], limit: int) -> EventLog:
        """Keep the first `limit` of `events`, and count them all."""
        return cls(len(events), tuple(events[:limit]))

    def to_dict(self) -> dict[str, Any]:
        """``count``, ``listed`` and ``events``, as ``metrics.json`` has them."""
        return {
            "count": self.total,
            "listed": len(self.events),
            "events": [asdict(e) for e in self.events],
        }
