"""Thresholds of the bag analysis (`MetricsConfig`), shared by every section and the plots.

Every threshold carries its unit in its name. The configuration is written into
``metrics.json`` (`config_json`) so a report states the rules it was computed with.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Final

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
        supervisor_fault_lead_s: A supervisor FAULT that starts up to this long before a
            node's fault still answers it (the supervisor may fault on the node's at-once
            status, stamped with the last state it had, before the status the bag holds).
        alive_periods: A node is alive to the end when its last status is at most this
            many of its median status periods before the last joint state.
        silent_gap_periods: Status gaps longer than this many median periods are silent.
        min_liveness_samples: Fewer statuses than this leave a node's liveness unknown.
        zero_torque_tol_nm: Applied torques this small count as zero torque.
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
    supervisor_fault_lead_s: float = 0.05
    alive_periods: float = 3.0
    silent_gap_periods: float = 5.0
    min_liveness_samples: int = 3
    zero_torque_tol_nm: float = 1e-9


def config_json(cfg: MetricsConfig) -> dict[str, Any]:
    """The ``config`` entry of ``metrics.json``: every field, limits as [lower, upper]."""
    raw = asdict(cfg)
    raw["joint_limits_rad"] = {k: list(v) for k, v in cfg.joint_limits_rad.items()}
    return raw
