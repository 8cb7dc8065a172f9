"""Tracking section: RMS, maximum and mean of the joint tracking error.

The error is ``e = q_ref - q``, the error of the impedance law (Eq. 23 of Sarajchi and
Sirlantzis 2023, whose Figure 13 shows it for the step test). The reference is held
from its last sample (zero-order hold) at each joint-state stamp and ignored where the
latest reference is older than ``max_reference_age_s`` or carries no value (a reference
without names, published in IDLE and FAULT). Only the joints both topics name are
tracked, in joint-state order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import (
    BoolArray,
    FloatArray,
    align_zoh,
    finite,
    sort_by_time,
)
from exo_control.analysis.series import ExoBagData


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


class TrackingArrays(NamedTuple):
    """Joint states and the held reference on the joint-state time base (sorted).

    Attributes:
        t_s: Joint-state times (n,).
        q_rad: Measured positions (n, joints).
        q_ref_rad: Held reference (n, joints), NaN where not valid.
        valid: Where the held reference is recent and finite (n,).
        joints: Joint names of the columns.
    """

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


@dataclass(frozen=True)
class TrackingSection:
    """The ``tracking`` section.

    Attributes:
        valid_samples: Joint states with a valid reference (the samples tracked).
        joints: Joint name to its figures, in joint-state order.
    """

    #: How the error is defined, as metrics.json states it.
    ERROR_DEFINITION: ClassVar[str] = "q_ref - q"

    valid_samples: int
    joints: dict[str, JointTracking]

    def to_dict(self) -> dict[str, Any]:
        """The ``tracking`` entry of ``metrics.json``."""
        return {
            "valid_samples": self.valid_samples,
            "error_definition": self.ERROR_DEFINITION,
            "joints": {k: asdict(v) for k, v in self.joints.items()},
        }


def tracking_section(track: TrackingArrays) -> TrackingSection:
    """Tracking figures over the samples of `track` that have a valid reference."""
    ok = track.valid
    per_joint = tracking_metrics(track.q_ref_rad[ok], track.q_rad[ok], track.joints)
    return TrackingSection(int(np.count_nonzero(ok)), per_joint)
