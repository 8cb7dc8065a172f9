"""The joint-level impedance law (exo_core.control.joint_impedance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_core.control.joint_impedance import (
    AgeRule,
    JointSetpoint,
    SetpointError,
    evaluate,
    setpoint_from_fields,
)
from exo_core.errors import ConfigError
from exo_core.joints import JointOrder

N = 3
LIMIT = np.array([30.0, 20.0, 10.0])


def setpoint(**changes: object) -> JointSetpoint:
    fields: dict[str, object] = {
        "position_rad": [0.2, -0.4, 0.1],
        "velocity_rad_s": [0.5, 0.0, -0.2],
        "stiffness_nm_per_rad": [80.0, 80.0, 50.0],
        "damping_nm_s_per_rad": [12.0, 12.0, 2.0],
        "feedforward_nm": [3.0, -1.0, 0.5],
        "effort_limit_nm": [math.inf, math.inf, math.inf],
    }
    fields.update(changes)
    return JointSetpoint.checked(**fields, n_joints=N)  # type: ignore[arg-type]


Q = np.array([0.1, -0.3, 0.0])
QD = np.array([0.2, 0.1, 0.0])


def test_fresh_setpoint_is_eq_23() -> None:
    sp = setpoint()
    out = evaluate(sp, Q, QD, LIMIT)
    kp, kd = np.array([80.0, 80.0, 50.0]), np.array([12.0, 12.0, 2.0])
    expected = kp * (sp.position_rad - Q) + kd * (sp.velocity_rad_s - QD) + sp.feedforward_nm
    np.testing.assert_allclose(out.total_nm, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.pd_nm, expected - sp.feedforward_nm, atol=1e-12)
    assert not out.saturated.any() and out.stiffness_scale == 1.0


def test_zero_gains_is_a_pure_torque_command() -> None:
    sp = JointSetpoint.torque([1.0, -2.0, 3.0], N)
    out = evaluate(sp, Q, QD, LIMIT)
    np.testing.assert_array_equal(out.total_nm, [1.0, -2.0, 3.0])
    np.testing.assert_array_equal(evaluate(JointSetpoint.zero(N), Q, QD, LIMIT).total_nm, 0.0)


def test_clipped_to_the_smaller_of_the_drivers_and_the_commands_limit() -> None:
    sp = setpoint(feedforward_nm=[100.0, -100.0, 4.0], effort_limit_nm=[50.0, 5.0, 1.0])
    out = evaluate(sp, Q, QD, LIMIT)
    assert out.total_nm[0] == 30.0  # the driver's limit is lower
    assert out.total_nm[1] == -5.0  # the command's limit is lower
    assert out.total_nm[2] == 1.0
    assert out.saturated.tolist() == [True, True, True]


def test_age_rule_ramps_stiffness_out_continuously_and_keeps_damping() -> None:
    rule = AgeRule(hold_s=0.005, timeout_s=0.05)
    sp = setpoint()
    ages = np.linspace(0.0, 0.05, 2001)
    totals = np.array([evaluate(sp, Q, QD, LIMIT, age_s=a, rule=rule).total_nm for a in ages])
    steps = np.abs(np.diff(totals, axis=0)).max()
    assert steps < 0.01  # no jump anywhere, hold and timeout included
    np.testing.assert_array_equal(totals[0], evaluate(sp, Q, QD, LIMIT).total_nm)
    at_timeout = evaluate(sp, Q, QD, LIMIT, age_s=0.05, rule=rule)
    damping_and_gravity = sp.damping_nm_s_per_rad * (sp.velocity_rad_s - QD) + sp.feedforward_nm
    np.testing.assert_allclose(at_timeout.total_nm, damping_and_gravity, atol=1e-12)
    assert rule.stiffness_scale(0.0275) == pytest.approx(0.5)
    assert not rule.expired(0.05) and rule.expired(0.0501) and rule.expired(math.nan)


def test_advance_moves_the_position_setpoint_along_its_velocity() -> None:
    rule = AgeRule(hold_s=0.01, timeout_s=0.05, advance=True)
    sp = setpoint()
    advanced = evaluate(sp, Q, QD, LIMIT, age_s=0.004, rule=rule)
    moved = setpoint(position_rad=sp.position_rad + sp.velocity_rad_s * 0.004)
    np.testing.assert_allclose(
        advanced.total_nm, evaluate(moved, Q, QD, LIMIT).total_nm, atol=1e-12
    )


@pytest.mark.parametrize(
    "change,match",
    [
        ({"position_rad": [0.0, math.nan, 0.0]}, r"position\[1\] is nan"),
        ({"feedforward_nm": [0.0, 0.0, math.inf]}, r"feedforward\[2\] is inf"),
        ({"stiffness_nm_per_rad": [1.0, -1.0, 1.0]}, "stiffness.* negative"),
        ({"damping_nm_s_per_rad": [1.0, 1.0]}, r"damping has shape \(2,\)"),
        ({"effort_limit_nm": [1.0, 0.0, 1.0]}, "effort_limit.* positive"),
        ({"effort_limit_nm": [1.0, math.nan, 1.0]}, r"effort_limit\[1\] is nan"),
        ({"velocity_rad_s": ["a", 0, 0]}, "velocity is not a list of numbers"),
    ],
)
def test_bad_setpoints_are_refused_with_the_field(change: dict[str, object], match: str) -> None:
    with pytest.raises(SetpointError, match=match):
        setpoint(**change)


def test_fields_are_mapped_to_the_model_order_and_names_checked() -> None:
    order = JointOrder(["hip", "knee", "ankle"])
    names = ["ankle", "hip", "knee"]
    fields = {
        "position": [3.0, 1.0, 2.0],
        "velocity": [0.0, 0.0, 0.0],
        "stiffness": [0.0, 0.0, 0.0],
        "damping": [0.0, 0.0, 0.0],
        "feedforward": [30.0, 10.0, 20.0],
        "effort_limit": [math.inf] * 3,
    }
    sp = setpoint_from_fields(names, fields, order)
    np.testing.assert_array_equal(sp.position_rad, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(sp.feedforward_nm, [10.0, 20.0, 30.0])
    with pytest.raises(SetpointError, match="unknown joint names"):
        setpoint_from_fields(["hip", "knee", "toe"], fields, order)
    with pytest.raises(SetpointError, match="3 joint names but 2"):
        setpoint_from_fields(names, {**fields, "damping": [0.0, 0.0]}, order)


def test_setpoint_arrays_are_read_only() -> None:
    sp = setpoint()
    with pytest.raises(ValueError):
        sp.stiffness_nm_per_rad[0] = 1e6


@pytest.mark.parametrize("hold,timeout", [(-1.0, 0.05), (0.05, 0.05), (0.0, math.inf)])
def test_bad_age_rules_are_refused(hold: float, timeout: float) -> None:
    with pytest.raises(ConfigError):
        AgeRule(hold, timeout)


def test_joint_order_refuses_huge_name_lists_at_once() -> None:
    """10 000 names (a hostile message) are refused in microseconds, before any lookup:
    the duplicate check was quadratic and held a node's thread for seconds."""
    import time

    from exo_core.errors import JointOrderError
    from exo_core.joints import MAX_MESSAGE_NAMES, JointOrder

    order = JointOrder(("hip", "knee", "ankle"))
    names = [f"j{i}" for i in range(10_000)]
    t0 = time.perf_counter()
    with pytest.raises(JointOrderError, match="more than any robot has"):
        order.positions(names)
    with pytest.raises(JointOrderError, match="more than any robot has"):
        order.take(names, [0.0] * len(names))
    assert time.perf_counter() - t0 < 0.01
    dupes = ["hip"] * MAX_MESSAGE_NAMES
    with pytest.raises(JointOrderError, match=r"duplicate joint names \['hip'\]"):
        order.positions(dupes)
