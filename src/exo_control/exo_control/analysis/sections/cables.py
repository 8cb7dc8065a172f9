"""Cables section: cable tensions against their bounds, and the allocation residual.

The tensions come from the hybrid quadratic programme of Prasad, El-Rich, Awad, Agrawal
and Khalaf 2023 (C-LREX): bounded between a taut minimum (7 N) and a maximum (100 N),
torque error first, effort second, so a solution exists even when the torque cannot be
met (``feasible`` false, a residual ``|B^T F - tau|`` above zero; tau = B^T F is their
Eq. 5). report.md sets the tensions beside their Fig. 9. A tension violates its bounds
when it is more than ``tension_tol_n`` outside them; NaN tensions are left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import (
    BoolArray,
    Event,
    EventLog,
    FloatArray,
    events_from_mask,
    finite,
)
from exo_control.analysis.series import ExoBagData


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
    """The ``cables`` section: tensions against their bounds, and the allocation residual.

    Attributes:
        samples: ``CableTensions`` messages.
        tension_min_n: Lowest lower bound of the run.
        tension_max_n: Highest upper bound of the run.
        cables: Cable name to its figures.
        violation_samples: Messages with at least one cable out of bounds.
        infeasible_samples: Messages whose allocation was infeasible.
        infeasible_events: Runs of infeasible messages.
        residual_norm_max_nm: Largest allocation residual.
        residual_norm_mean_nm: Mean allocation residual.
        residual_norm_rms_nm: RMS allocation residual.
        torque_error_max_nm: Joint name to its largest ``|tau_desired - tau_achieved|``.
        events: Tension violations (cable by cable), then infeasible runs.
    """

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
    events: EventLog

    def to_dict(self) -> dict[str, Any]:
        """The ``cables`` entry of ``metrics.json`` (the events flattened in at the end)."""
        out = asdict(self)
        del out["events"]
        return {**out, **self.events.to_dict()}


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
    max_events: int = 200,
) -> CableMetrics:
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
        max_events: Longest event list kept.

    Returns:
        The figures, with the violation and infeasibility events.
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
    return CableMetrics(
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
        events=EventLog.first(events, max_events),
    )


def cables_section(data: ExoBagData, cfg: MetricsConfig) -> CableMetrics | None:
    """Cable figures of the bag's ``/exo/cable_tensions``, sorted by stamp.

    Args:
        data: The bag.
        cfg: Tolerance on the bounds and list length.

    Returns:
        The section, or None without cable tensions.
    """
    ct = data.cable_tensions
    if ct is None:
        return None
    order = np.argsort(ct.stamp_ns, kind="stable")
    return cable_metrics(
        data.rel_s(ct.stamp_ns[order]),
        ct.tension_n[order],
        ct.tension_min_n[order],
        ct.tension_max_n[order],
        ct.residual_norm_nm[order],
        ct.feasible[order],
        ct.cable_names,
        ct.torque_desired_nm[order],
        ct.torque_achieved_nm[order],
        ct.joint_names,
        cfg.tension_tol_n,
        cfg.max_events,
    )
