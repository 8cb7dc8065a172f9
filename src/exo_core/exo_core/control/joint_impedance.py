"""The joint-level impedance law a joint driver closes at its own rate (ROS-free).

A controller streams, per joint, a setpoint (position q_d, velocity qd_d), a stiffness
Kp, a damping Kd, a feedforward torque tau_ff (the gravity term of Eq. 23 of Sarajchi &
Sirlantzis, and any reference feedforward) and its torque limit; the driver evaluates

    u = Kp (q_d - q) + Kd (qd_d - qd) + tau_ff,   clipped to +-min(driver limit, command limit)

on its own newest measured state every period: the shape of the joint command of the
MIT Cheetah and Unitree motor interfaces, and exactly Eq. 23 when Kp, Kd, q_d, qd_d are
the controller's gains and reference and tau_ff = G(q). Zero stiffness and damping make
a pure torque command. The controller evaluates the same function for the torque it
predicts, so at age zero on the same state the two agree bit for bit.

Age rule (`AgeRule`), on the age of a setpoint when it is used: younger than `hold_s`
it is used as is; from `hold_s` to `timeout_s` the stiffness ramps linearly to zero (the
joint keeps its damping and the last feedforward, i.e. gravity compensation); older than
`timeout_s` the setpoint has expired (the driver latches a fault). With `advance` the
position setpoint is moved along its velocity by its age, q_d + qd_d * age.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from exo_core.errors import ConfigError, ExoError, JointOrderError
from exo_core.joints import JointOrder

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The setpoint's fields, in the order of `JointSetpoint` and of the message.
FIELDS = ("position", "velocity", "stiffness", "damping", "feedforward", "effort_limit")
#: Each field's name in exo_msgs/JointTorqueCommand (all empty there: a pure torque command).
MESSAGE_FIELDS = {
    "position": "position",
    "velocity": "velocity",
    "stiffness": "stiffness",
    "damping": "damping",
    "feedforward": "effort_feedforward",
    "effort_limit": "effort_limit",
}


class SetpointError(ExoError):
    """A joint setpoint was refused; `reason` names the field and why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class JointSetpoint:
    """One joint-level impedance command, in the model's joint order.

    All arrays have one entry per joint and are finite; stiffness and damping are
    non-negative; effort_limit is positive (use inf for "the driver's limit").
    """

    position_rad: FloatArray
    velocity_rad_s: FloatArray
    stiffness_nm_per_rad: FloatArray
    damping_nm_s_per_rad: FloatArray
    feedforward_nm: FloatArray
    effort_limit_nm: FloatArray

    @classmethod
    def checked(
        cls,
        position_rad: npt.ArrayLike,
        velocity_rad_s: npt.ArrayLike,
        stiffness_nm_per_rad: npt.ArrayLike,
        damping_nm_s_per_rad: npt.ArrayLike,
        feedforward_nm: npt.ArrayLike,
        effort_limit_nm: npt.ArrayLike,
        n_joints: int,
    ) -> JointSetpoint:
        """A setpoint from array-likes, validated.

        Raises:
            SetpointError: a wrong length, a non-number, a non-finite value (the limit may
                be +inf), a negative gain or a limit that is not positive.
        """
        values = []
        raw = (
            position_rad,
            velocity_rad_s,
            stiffness_nm_per_rad,
            damping_nm_s_per_rad,
            feedforward_nm,
            effort_limit_nm,
        )
        for name, value in zip(FIELDS, raw, strict=True):
            try:
                array = np.array(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise SetpointError(f"{name} is not a list of numbers") from None
            if array.shape != (n_joints,):
                raise SetpointError(f"{name} has shape {array.shape}, expected ({n_joints},)")
            values.append(array)
        for name, array in zip(FIELDS, values, strict=True):
            bad = np.isnan(array) if name == "effort_limit" else ~np.isfinite(array)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise SetpointError(f"{name}[{i}] is {array[i]}")
        for name, array in zip(FIELDS[2:4], values[2:4], strict=True):
            if (array < 0).any():
                i = int(np.flatnonzero(array < 0)[0])
                raise SetpointError(f"{name}[{i}] is negative ({array[i]})")
        if (values[5] <= 0).any():
            i = int(np.flatnonzero(values[5] <= 0)[0])
            raise SetpointError(f"effort_limit[{i}] must be positive, got {values[5][i]}")
        for array in values:
            array.setflags(write=False)
        return cls(*values)

    @classmethod
    def torque(cls, tau_nm: npt.ArrayLike, n_joints: int) -> JointSetpoint:
        """A pure torque command (zero stiffness and damping, no limit of its own).

        Raises:
            SetpointError: as `checked`.
        """
        zeros = np.zeros(n_joints)
        inf = np.full(n_joints, math.inf)
        return cls.checked(zeros, zeros, zeros, zeros, tau_nm, inf, n_joints)

    @classmethod
    def zero(cls, n_joints: int) -> JointSetpoint:
        """Zero torque."""
        return cls.torque(np.zeros(n_joints), n_joints)


def setpoint_from_fields(
    names: Sequence[object],
    fields: dict[str, object],
    order: JointOrder,
) -> JointSetpoint:
    """A setpoint from a message's per-name arrays, mapped to the model's order.

    Args:
        names: the message's joint names, in any order.
        fields: each of FIELDS to its array parallel to `names`.
        order: the model's joint order.

    Raises:
        SetpointError: names that do not match the model, or a field as `JointSetpoint.checked`.
    """
    mapped = []
    try:
        for name in FIELDS:
            mapped.append(order.take(names, fields[name], name))
    except JointOrderError as exc:
        raise SetpointError(exc.reason) from None
    position, velocity, stiffness, damping, feedforward, limit = mapped
    return JointSetpoint.checked(
        position, velocity, stiffness, damping, feedforward, limit, len(order)
    )


@dataclass(frozen=True)
class AgeRule:
    """How a driver uses a setpoint as it ages (see the module docstring)."""

    hold_s: float
    timeout_s: float
    advance: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ConfigError(f"hold_s must be finite and >= 0, got {self.hold_s}")
        if not (math.isfinite(self.timeout_s) and self.timeout_s > self.hold_s):
            raise ConfigError(
                f"timeout_s must be finite and > hold_s ({self.hold_s}), got {self.timeout_s}"
            )
        if not isinstance(self.advance, bool):
            raise ConfigError(f"advance must be a bool, got {self.advance!r}")

    def stiffness_scale(self, age_s: float) -> float:
        """1 up to hold_s, linear to 0 at timeout_s, 0 beyond (and for a NaN age)."""
        if age_s <= self.hold_s:
            return 1.0
        if age_s < self.timeout_s:
            return (self.timeout_s - age_s) / (self.timeout_s - self.hold_s)
        return 0.0

    def expired(self, age_s: float) -> bool:
        """Whether a setpoint of this age must not be used (a NaN age has expired)."""
        return not age_s <= self.timeout_s


class Torque(NamedTuple):
    """The law's output (N·m, model order)."""

    total_nm: FloatArray
    """What to apply: pd + feedforward, clipped."""
    pd_nm: FloatArray
    """Kp (q_d - q) + Kd (qd_d - qd), with the age's stiffness scale."""
    saturated: BoolArray
    """Per joint, whether the total was clipped."""
    stiffness_scale: float
    """The age rule's scale of Kp (1 when fresh)."""


def evaluate(
    setpoint: JointSetpoint,
    q_rad: FloatArray,
    qd_rad_s: FloatArray,
    limit_nm: FloatArray,
    *,
    age_s: float = 0.0,
    rule: AgeRule | None = None,
) -> Torque:
    """The torque of `setpoint` on the state (q, qd): the law of the module docstring.

    Args:
        setpoint: the command.
        q_rad: the measured positions, model order (finite; the driver's own state).
        qd_rad_s: the measured velocities, model order (finite).
        limit_nm: the driver's torque limit per joint (positive).
        age_s: the setpoint's age at use (s); only used with a rule.
        rule: the age rule; None evaluates the setpoint as is (age zero).

    The caller checks `rule.expired(age_s)` first: an expired setpoint is not evaluated.
    """
    scale = 1.0
    q_d = setpoint.position_rad
    if rule is not None:
        scale = rule.stiffness_scale(age_s)
        if rule.advance and age_s > 0:
            q_d = q_d + setpoint.velocity_rad_s * age_s
    kp = setpoint.stiffness_nm_per_rad if scale == 1.0 else setpoint.stiffness_nm_per_rad * scale
    pd = kp * (q_d - q_rad)
    pd += setpoint.damping_nm_s_per_rad * (setpoint.velocity_rad_s - qd_rad_s)
    raw = pd + setpoint.feedforward_nm
    limit = np.minimum(limit_nm, setpoint.effort_limit_nm)
    total = np.clip(raw, -limit, limit)
    return Torque(total, pd, np.abs(raw) > limit, scale)
