"""Torque section: peak and RMS of the commanded torques, saturation and command status.

The command is the impedance law of Sarajchi and Sirlantzis 2023 (Eq. 23): a PD term
plus gravity compensation G(q), each recorded apart; report.md sets them beside the
paper's Fig. 15. Peaks are of ``|tau|``; NaN samples are left out of every figure.
Saturation is counted in runs of saturated samples per joint, and the time saturated as
samples times the median command period. A command is nominal when its status is
``ACTIVE`` (``OK`` in older bags: full PD plus gravity).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import (
    BoolArray,
    EventLog,
    FloatArray,
    events_from_mask,
    finite,
    median_period_s,
    sort_by_time,
    true_runs,
)
from exo_control.analysis.series import ExoBagData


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


@dataclass(frozen=True)
class TorqueSection:
    """The ``torque`` section.

    Attributes:
        samples: Torque commands.
        joints: Joint name to its figures, in command order.
        saturation: Saturation runs of every joint (``detail`` is the joint).
        status_counts: Command status name to count.
        status_nominal: Name of the nominal status.
        status_not_nominal: Runs of commands whose status is not the nominal one.
    """

    samples: int
    joints: dict[str, JointTorque]
    saturation: EventLog
    status_counts: dict[str, int]
    status_nominal: str
    status_not_nominal: EventLog

    def to_dict(self) -> dict[str, Any]:
        """The ``torque`` entry of ``metrics.json``."""
        return {
            "samples": self.samples,
            "joints": {k: asdict(v) for k, v in self.joints.items()},
            "saturation_events_total": self.saturation.total,
            "saturation": self.saturation.to_dict(),
            "status_counts": dict(self.status_counts),
            "status_nominal": self.status_nominal,
            "status_not_nominal": self.status_not_nominal.to_dict(),
        }


def torque_section(data: ExoBagData, cfg: MetricsConfig) -> TorqueSection | None:
    """Torque figures of the bag's commands, sorted by header stamp.

    Args:
        data: The bag.
        cfg: Nominal period (when the commands are too few for a median) and list length.

    Returns:
        The section, or None without torque commands.
    """
    cmd = data.torque_command
    if cmd is None:
        return None
    order = sort_by_time(cmd.stamp_ns)

    def by_time(a: NDArray[Any]) -> NDArray[Any]:
        return a if order is None else a[order]

    t_cmd = data.rel_s(by_time(cmd.stamp_ns))
    period = median_period_s(t_cmd, cfg.period_s)
    sat = by_time(cmd.saturated)
    joints = torque_metrics(
        by_time(cmd.effort_nm),
        by_time(cmd.effort_pd_nm),
        by_time(cmd.effort_gravity_nm),
        sat,
        cmd.joint_names,
        period,
    )
    sat_events = [
        e
        for j, name in enumerate(cmd.joint_names)
        for e in events_from_mask(t_cmd, sat[:, j], "saturation", name)
    ]
    status = by_time(cmd.status)
    nominal = cmd.nominal_status
    status_events = events_from_mask(t_cmd, status != nominal, "status_not_nominal")
    return TorqueSection(
        samples=int(t_cmd.shape[0]),
        joints=joints,
        saturation=EventLog.first(sat_events, cfg.max_events),
        status_counts=status_counts(status, cmd.status_names),
        status_nominal=cmd.status_names.get(nominal, str(nominal)),
        status_not_nominal=EventLog.first(status_events, cfg.max_events),
    )
