"""Joint-limits section: how close each joint came to its range of motion, and beyond.

The ranges are configuration (``joint_limits_rad``, by default the anatomical reading of
docs/CONVENTIONS.md); joints without a configured range are left out. A joint is near a
limit from the sample its margin drops below ``limit_margin_rad`` until the margin
exceeds ``limit_margin_rad + limit_hysteresis_rad`` (so noise around the threshold makes
one event, not many); it violates a limit where the margin is negative. Computed from
joint states alone, so always present.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import (
    Event,
    EventLog,
    FloatArray,
    events_from_mask,
    finite,
    hysteresis_mask,
)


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


@dataclass(frozen=True)
class JointLimitsSection:
    """The ``joint_limits`` section.

    Attributes:
        margin_rad: Distance to a limit that counts as near it.
        hysteresis_rad: Extra distance needed to leave the near-limit state.
        joints: Joint name to its figures (joints with a configured range).
        events: Near-limit and violation events of every joint, joint by joint.
    """

    margin_rad: float
    hysteresis_rad: float
    joints: dict[str, JointLimit]
    events: EventLog

    @property
    def margin_deg(self) -> float:
        """`margin_rad` in degrees."""
        return math.degrees(self.margin_rad)

    @property
    def proximity_events(self) -> int:
        """Near-limit events of all joints."""
        return sum(v.proximity_events for v in self.joints.values())

    @property
    def violation_samples(self) -> int:
        """Samples beyond a limit, over all joints."""
        return sum(v.violation_samples for v in self.joints.values())

    def to_dict(self) -> dict[str, Any]:
        """The ``joint_limits`` entry of ``metrics.json``."""
        return {
            "margin_rad": self.margin_rad,
            "margin_deg": self.margin_deg,
            "hysteresis_rad": self.hysteresis_rad,
            "joints": {k: asdict(v) for k, v in self.joints.items()},
            **self.events.to_dict(),
        }


def joint_limits_section(
    t_s: FloatArray,
    q_rad: FloatArray,
    joints: Sequence[str],
    cfg: MetricsConfig,
    period_s: float,
) -> JointLimitsSection:
    """The section of sorted joint states (arguments as `joint_limit_metrics`)."""
    figures, events = joint_limit_metrics(t_s, q_rad, joints, cfg, period_s)
    return JointLimitsSection(
        cfg.limit_margin_rad,
        cfg.limit_hysteresis_rad,
        figures,
        EventLog.first(events, cfg.max_events),
    )
