"""Tests of exo_control.impedance: Eq. 23, saturation, staleness, ramps, Section 5."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exo_control.errors import ControlError
from exo_control.impedance import (
    PAPER_KD_NM_S_PER_RAD,
    PAPER_KP_NM_PER_RAD,
    ControllerConfig,
    ControlStatus,
    ImpedanceController,
    ImpedanceGains,
    TorqueLimits,
    is_fresh,
    lyapunov_v,
    lyapunov_v_dot,
)
from exo_core.errors import ConfigError

RNG_SEED = 20230606
BIG_LIMITS = TorqueLimits.from_values([1e6, 1e6, 1e6])
WIDE_GAINS = ImpedanceGains.from_values(
    PAPER_KP_NM_PER_RAD, PAPER_KD_NM_S_PER_RAD, kp_max=[1e4] * 3, kd_max=[1e3] * 3
)


# --- a closed-form planar 3-link pendulum (hip, knee, ankle) ------------------------
# Absolute link angles phi = T q (T lower-triangular ones), measured from the downward
# vertical. With mu_ab as below, M_phi[a, b] = mu_ab cos(phi_a - phi_b) and
# C_phi[a, b] = mu_ab sin(phi_a - phi_b) phid_b; G_phi[a] = g w_a sin(phi_a).


class Pendulum3:
    def __init__(self, m, lengths, com, izz, g=9.81):
        self.m = np.asarray(m, float)
        self.l = np.asarray(lengths, float)
        self.c = np.asarray(com, float)
        self.izz = np.asarray(izz, float)
        self.g = g
        n = 3
        tail = np.array([self.m[k + 1 :].sum() for k in range(n)])  # mass beyond link k
        mu = np.zeros((n, n))
        for a in range(n):
            mu[a, a] = self.izz[a] + self.m[a] * self.c[a] ** 2 + self.l[a] ** 2 * tail[a]
            for b in range(a + 1, n):
                mu[a, b] = mu[b, a] = self.l[a] * (self.m[b] * self.c[b] + self.l[b] * tail[b])
        self.mu = mu
        self.w = self.m * self.c + self.l * tail
        self.T = np.tril(np.ones((n, n)))

    def mass(self, q):
        phi = self.T @ q
        return self.T.T @ (self.mu * np.cos(phi[:, None] - phi[None, :])) @ self.T

    def coriolis(self, q, qd):
        phi, phid = self.T @ q, self.T @ qd
        c_phi = self.mu * np.sin(phi[:, None] - phi[None, :]) * phid[None, :]
        return self.T.T @ c_phi @ self.T

    def gravity(self, q):
        return self.T.T @ (self.g * self.w * np.sin(self.T @ q))


# A child-sized leg (masses and lengths near Table 5 of the 000 paper, foot inertia
# enlarged so the test ODE is not stiff).
PLANT = Pendulum3(m=[4.5, 3.0, 2.2], lengths=[0.30, 0.32, 0.235], com=[0.15, 0.16, 0.06],
                  izz=[0.036, 0.024, 0.02])  # fmt: skip


def make_controller(**kwargs):
    cfg = dict(gains=WIDE_GAINS, torque_limits=BIG_LIMITS, pd_ramp_s=0.5)
    cfg.update(kwargs)
    return ImpedanceController(ControllerConfig(**cfg))


def settle_ramp(ctrl, q=None):
    """Start the ramp at t = 0; calls from t >= ramp time then give the full PD."""
    q = np.zeros(3) if q is None else q
    ctrl.compute(q, np.zeros(3), q, None, np.zeros(3), np.zeros(3), True, True, now_s=0.0)


# --- the plant itself ---------------------------------------------------------------


def test_plant_mdot_minus_2c_is_skew():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        q, qd = rng.uniform(-1.5, 1.5, 3), rng.uniform(-3, 3, 3)
        h = 1e-6
        mdot = (PLANT.mass(q + h * qd) - PLANT.mass(q - h * qd)) / (2 * h)
        n = mdot - 2 * PLANT.coriolis(q, qd)
        np.testing.assert_allclose(n, -n.T, atol=1e-7)


def test_plant_gravity_is_gradient_of_potential():
    def potential(q):
        phi = PLANT.T @ q
        return -PLANT.g * float(PLANT.w @ np.cos(phi))

    q = np.array([0.3, -0.7, 0.2])
    h = 1e-6
    grad = [(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(PLANT.gravity(q), grad, atol=1e-7)


# --- Eq. 23 -------------------------------------------------------------------------


def test_exact_formula_on_random_inputs():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(200):
        kp = rng.uniform(1, 300, 3)
        kd = rng.uniform(0.1, 30, 3)
        f = rng.uniform(0, 1)
        gains = ImpedanceGains.from_values(kp, kd, kp_max=[1e4] * 3, kd_max=[1e3] * 3)
        ctrl = make_controller(gains=gains, human_gravity_fraction=f)
        q, qd, q_ref, qd_ref = (rng.normal(size=3) for _ in range(4))
        g_exo, g_human = rng.normal(scale=10, size=3), rng.normal(scale=10, size=3)
        ctrl.compute(q, qd, q_ref, qd_ref, g_exo, g_human, True, True, now_s=0.0)
        out = ctrl.compute(q, qd, q_ref, qd_ref, g_exo, g_human, True, True, now_s=1.0)
        expected_pd = np.diag(kp) @ (q_ref - q) + np.diag(kd) @ (qd_ref - qd)
        expected_g = g_exo + f * g_human
        np.testing.assert_allclose(out.pd_nm, expected_pd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out.gravity_nm, expected_g, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out.total_nm, expected_pd + expected_g, rtol=1e-12, atol=1e-12)
        assert out.status is ControlStatus.ACTIVE
        assert out.pd_scale == 1.0
        assert not out.saturated.any()


def test_joint_level_setpoint_gives_the_controllers_torque_exactly():
    """A driver evaluating the command's setpoint on the same state gets the same torque,
    bit for bit, in every status: ramping, active, saturated, gravity only, stale state."""
    from exo_core.control.joint_impedance import evaluate

    rng = np.random.default_rng(RNG_SEED)
    driver_limit = np.array([150.0, 70.0, 168.0])  # at least the controller's
    limits = TorqueLimits.from_values([60.0, 60.0, 30.0])
    ctrl = make_controller(torque_limits=limits, pd_ramp_s=0.5)
    statuses = set()
    for i in range(300):
        q, qd, q_ref, qd_ref = (rng.normal(size=3) for _ in range(4))
        g_exo, g_human = rng.normal(scale=20, size=3), rng.normal(scale=10, size=3)
        fresh_ref = i not in (100, 101)  # gravity only, then the ramp again
        fresh_state = i != 200
        out = ctrl.compute(
            q, qd, q_ref, qd_ref, g_exo, g_human, fresh_state, fresh_ref, now_s=0.01 * i
        )
        statuses.add(out.status)
        again = evaluate(out.setpoint, q, qd, driver_limit)
        np.testing.assert_array_equal(again.total_nm, out.total_nm)
        np.testing.assert_array_equal(again.saturated, out.saturated)
    assert {ControlStatus.RAMPING, ControlStatus.ACTIVE, ControlStatus.REFERENCE_STALE} <= statuses
    assert ControlStatus.STATE_STALE in statuses


def test_paper_defaults():
    gains = ImpedanceGains()
    np.testing.assert_array_equal(gains.kp_nm_per_rad, [80, 80, 50])
    np.testing.assert_array_equal(gains.kd_nm_s_per_rad, [12, 12, 2])
    np.testing.assert_array_equal(gains.kp_matrix, np.diag([80, 80, 50]))
    assert ControllerConfig().human_gravity_fraction == 1.0


def test_qd_ref_none_means_zero():
    ctrl = make_controller()
    settle_ramp(ctrl)
    q, qd, q_ref = np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.1, -0.2]), np.zeros(3)
    a = ctrl.compute(q, qd, q_ref, None, np.zeros(3), np.zeros(3), True, True, now_s=1.0)
    b = ctrl.compute(q, qd, q_ref, np.zeros(3), np.zeros(3), np.zeros(3), True, True, now_s=1.0)
    np.testing.assert_array_equal(a.total_nm, b.total_nm)


def test_human_gravity_fraction_only_scales_the_human_part():
    g_exo, g_human = np.array([3.0, -2.0, 1.0]), np.array([10.0, 5.0, -1.0])
    for f in (0.0, 0.25, 1.0):
        ctrl = make_controller(human_gravity_fraction=f)
        out = ctrl.compute(np.zeros(3), np.zeros(3), None, None, g_exo, g_human, True, False,
                           now_s=0.0)  # fmt: skip
        np.testing.assert_allclose(out.gravity_nm, g_exo + f * g_human)


def test_saturation_clips_total_and_reports():
    limits = TorqueLimits.from_values([10.0, 20.0, 5.0])
    ctrl = make_controller(torque_limits=limits)
    settle_ramp(ctrl)
    q_ref = np.array([1.0, -1.0, 0.01])  # Kp e = 80, -80, 0.5 N·m
    out = ctrl.compute(np.zeros(3), np.zeros(3), q_ref, None, np.zeros(3), np.zeros(3), True,
                       True, now_s=1.0)  # fmt: skip
    np.testing.assert_allclose(out.total_nm, [10.0, -20.0, 0.5])
    np.testing.assert_array_equal(out.saturated, [True, True, False])
    np.testing.assert_allclose(out.pd_nm, [80.0, -80.0, 0.5])  # parts are reported unclipped


def test_gravity_alone_can_saturate():
    ctrl = make_controller(torque_limits=TorqueLimits.from_values([1.0, 1.0, 1.0]))
    out = ctrl.compute(np.zeros(3), np.zeros(3), None, None, [5.0, -5.0, 0.5], np.zeros(3),
                       True, False, now_s=0.0)  # fmt: skip
    np.testing.assert_allclose(out.total_nm, [1.0, -1.0, 0.5])
    np.testing.assert_array_equal(out.saturated, [True, True, False])


# --- stale and missing inputs --------------------------------------------------------


def test_missing_and_stale_reference_give_gravity_only():
    ctrl = make_controller()
    g = np.array([4.0, 2.0, 0.5])
    q = np.array([0.2, -0.3, 0.1])
    out = ctrl.compute(q, np.ones(3), None, None, g, np.zeros(3), True, True, now_s=0.0)
    assert out.status is ControlStatus.REFERENCE_MISSING
    np.testing.assert_array_equal(out.pd_nm, 0.0)
    np.testing.assert_array_equal(out.total_nm, g)
    assert "gravity" in out.reason
    out = ctrl.compute(q, np.ones(3), np.zeros(3), None, g, np.zeros(3), True, False, now_s=0.1)
    assert out.status is ControlStatus.REFERENCE_STALE
    np.testing.assert_array_equal(out.total_nm, g)


def test_stale_state_gives_gravity_of_last_valid_posture():
    ctrl = make_controller()
    out = ctrl.compute(None, None, None, None, None, None, False, True, now_s=0.0)
    assert out.status is ControlStatus.NO_STATE
    np.testing.assert_array_equal(out.total_nm, 0.0)
    q = np.array([0.4, -0.6, 0.1])
    g = PLANT.gravity(q)
    ctrl.compute(q, np.zeros(3), q + 0.1, None, g, np.zeros(3), True, True, now_s=0.1)
    out = ctrl.compute(q + 1.0, np.ones(3), q, None, g + 50, g, False, True, now_s=0.2)
    assert out.status is ControlStatus.STATE_STALE
    np.testing.assert_array_equal(out.pd_nm, 0.0)
    np.testing.assert_allclose(out.total_nm, g)


def test_reference_ramp_has_no_torque_jump():
    """Fresh -> stale -> fresh: after the return the PD part grows from zero."""
    dt = 1e-3
    ramp = 0.2
    ctrl = make_controller(pd_ramp_s=ramp)
    q = np.array([0.1, -0.2, 0.05])
    q_ref = np.array([0.5, -0.9, 0.2])  # large error: Kp e = 32, -56, 7.5 N·m
    g = PLANT.gravity(q)
    totals, statuses = [], []
    for k in range(1500):
        t = k * dt
        fresh = not (0.5 <= t < 0.8)
        out = ctrl.compute(q, np.zeros(3), q_ref, None, g, np.zeros(3), True, fresh, now_s=t)
        totals.append(out.total_nm)
        statuses.append(out.status)
    totals = np.array(totals)
    pd_full = np.abs(np.array(PAPER_KP_NM_PER_RAD) * (q_ref - q))
    bound = pd_full * dt / ramp * (1 + 1e-6)  # float rounding of the time stamps
    steps = np.abs(np.diff(totals, axis=0))
    k_stale = round(0.5 / dt)
    # Ramp-in at start-up and after the stale period: bounded change per call.
    assert np.all(np.delete(steps, k_stale - 1, axis=0) <= bound)
    # The one drop to gravity-only when the reference goes stale (a release, not a push).
    np.testing.assert_allclose(totals[k_stale], g)
    assert statuses[0] is ControlStatus.RAMPING
    assert statuses[k_stale] is ControlStatus.REFERENCE_STALE
    assert statuses[-1] is ControlStatus.ACTIVE
    np.testing.assert_allclose(totals[-1], pd_full * np.sign(q_ref - q) + g)


def test_state_stale_restarts_the_ramp():
    ctrl = make_controller(pd_ramp_s=0.1)
    q, q_ref, z = np.zeros(3), np.full(3, 0.1), np.zeros(3)
    ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=0.0)
    assert ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=0.2).pd_scale == 1.0
    ctrl.compute(None, None, q_ref, None, None, None, False, True, now_s=0.3)
    out = ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=0.31)
    assert out.pd_scale == 0.0
    assert ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=0.36).pd_scale == pytest.approx(
        0.5
    )


@pytest.mark.parametrize(
    "bad",
    [
        dict(q=[np.nan, 0, 0]),
        dict(qd=[0, np.inf, 0]),
        dict(q_ref=[0, 0, np.nan]),
        dict(qd_ref=[np.nan, 0, 0]),
        dict(g_exo=[0, np.nan, 0]),
        dict(g_human=[0, 0, -np.inf]),
        dict(q=[0, 0]),
        dict(q_ref=[0, 0, 0, 0]),
        dict(g_exo=[[0, 0, 0]]),
        dict(qd=None),
        dict(q="abc"),
    ],
)
def test_bad_inputs_raise_control_error(bad):
    ctrl = make_controller()
    args = dict(q=np.zeros(3), qd=np.zeros(3), q_ref=np.zeros(3), qd_ref=np.zeros(3),
                g_exo=np.zeros(3), g_human=np.zeros(3))  # fmt: skip
    args.update(bad)
    with pytest.raises(ControlError):
        ctrl.compute(args["q"], args["qd"], args["q_ref"], args["qd_ref"], args["g_exo"],
                     args["g_human"], True, True, now_s=0.0)  # fmt: skip


def test_nan_with_stale_reference_still_rejected_and_safe_output():
    ctrl = make_controller()
    q = np.array([0.1, 0.0, 0.0])
    g = np.array([1.0, 2.0, 3.0])
    ctrl.compute(q, np.zeros(3), None, None, g, np.zeros(3), True, False, now_s=0.0)
    with pytest.raises(ControlError, match="q"):
        ctrl.compute([np.nan, 0, 0], np.zeros(3), None, None, g, np.zeros(3), True, False,
                     now_s=0.001)  # fmt: skip
    with pytest.raises(ControlError):
        ctrl.compute(q, np.zeros(3), None, None, g, np.zeros(3), True, True, now_s=math.nan)
    safe = ctrl.safe_output()
    assert safe.status is ControlStatus.SAFE_OUTPUT
    np.testing.assert_array_equal(safe.total_nm, g)
    np.testing.assert_array_equal(safe.pd_nm, 0.0)


def test_is_fresh():
    assert is_fresh(1.0, 1.004, 0.005)
    assert not is_fresh(1.0, 1.006, 0.005)
    assert not is_fresh(None, 1.0, 0.005)
    assert not is_fresh(math.nan, 1.0, 0.005)
    assert not is_fresh(2.0, 1.0, 0.005)  # from the future


# --- gains -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kp", "kd", "match"),
    [
        ([80, -80, 50], [12, 12, 2], "strictly positive"),
        ([80, 0, 50], [12, 12, 2], "strictly positive"),
        ([80, 80, 50], [12, np.nan, 2], "non-finite"),
        ([80, 80, 50], [12, 12, np.inf], "non-finite"),
        ([[80, 1, 0], [0, 80, 0], [0, 0, 50]], [12, 12, 2], "diagonal"),
        ([80, 80], [12, 12, 2], "expected 3"),
        ([80, 80, 50], [12, 12, 2, 4], "expected 3"),
        ([80, 80, 500], [12, 12, 2], "ceiling"),
        ([80, 80, 50], [12, 12, 5], "ceiling"),
        ("high", [12, 12, 2], "numeric"),
    ],
)
def test_gain_validation(kp, kd, match):
    with pytest.raises(ConfigError, match=match):
        ImpedanceGains.from_values(kp, kd)
    ctrl = ImpedanceController()
    result = ctrl.update_gains(kp, kd)
    assert not result.ok
    assert match in result.reason
    np.testing.assert_array_equal(ctrl.gains.kp_nm_per_rad, PAPER_KP_NM_PER_RAD)


def test_diagonal_matrix_gains_accepted_and_frozen():
    gains = ImpedanceGains.from_values(np.diag([80.0, 70.0, 40.0]), np.diag([10.0, 10.0, 1.0]))
    np.testing.assert_array_equal(gains.kp_nm_per_rad, [80, 70, 40])
    with pytest.raises(ValueError):
        gains.kp_nm_per_rad[0] = 1.0
    with pytest.raises(AttributeError):
        gains.kp_nm_per_rad = np.ones(3)  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(human_gravity_fraction=-0.1),
        dict(human_gravity_fraction=1.5),
        dict(human_gravity_fraction=math.nan),
        dict(pd_ramp_s=0.0),
        dict(state_timeout_s=-1.0),
        dict(reference_timeout_s=math.inf),
    ],
)
def test_controller_config_validation(kwargs):
    with pytest.raises(ConfigError):
        ControllerConfig(**kwargs)


def test_torque_limit_validation():
    with pytest.raises(ConfigError):
        TorqueLimits.from_values([10, 0, 10])
    with pytest.raises(ConfigError):
        TorqueLimits.from_values([10, 10])


def test_gain_update_blends_without_jump():
    dt, ramp = 1e-3, 0.1
    ctrl = make_controller(pd_ramp_s=ramp)
    q, q_ref, z = np.zeros(3), np.array([0.2, -0.2, 0.1]), np.zeros(3)
    ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=0.0)
    before = ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=1.0)
    assert ctrl.update_gains([160, 40, 25], [12, 12, 2]).ok
    totals = [before.total_nm]
    for k in range(1, 200):
        out = ctrl.compute(q, z, q_ref, None, z, z, True, True, now_s=1.0 + k * dt)
        totals.append(out.total_nm)
    steps = np.abs(np.diff(np.array(totals), axis=0))
    bound = np.abs((np.array([160, 40, 25]) - PAPER_KP_NM_PER_RAD) * q_ref) * dt / ramp
    assert np.all(steps <= bound * (1 + 1e-6))
    np.testing.assert_allclose(totals[-1], np.array([160, 40, 25]) * q_ref)
    assert out.status is ControlStatus.ACTIVE
    np.testing.assert_array_equal(ctrl.effective_kp_nm_per_rad, [160, 40, 25])


# --- Section 5: Lyapunov ---------------------------------------------------------------


def test_lyapunov_helpers():
    m = np.diag([2.0, 1.0, 0.5])
    v = lyapunov_v([0, 0, 0], [1, 0, 2], [1, 0, 0], m, [80, 80, 50])
    assert v == pytest.approx(0.5 * (2 + 0.5 * 4) + 0.5 * 80)
    assert lyapunov_v_dot([1, 2, 0], [12, 12, 2]) == pytest.approx(-(12 + 48))
    assert lyapunov_v([0, 0, 0], [1, 0, 2], [1, 0, 0], m, np.diag([80, 80, 50])) == v


def test_v_decreases_under_pd_plus_exact_gravity():
    """Eqs. 26-31: with G exact, V is non-increasing and tends to zero (constant reference)."""
    ctrl = make_controller(human_gravity_fraction=1.0, pd_ramp_s=1e-3)
    settle_ramp(ctrl)
    kp = np.array(PAPER_KP_NM_PER_RAD)
    kd = np.array(PAPER_KD_NM_S_PER_RAD)
    q_ref = np.radians([20.0, -40.0, 10.0])
    q0 = np.radians([-10.0, -5.0, -5.0])

    def rhs(_t, x):
        q, qd = x[:3], x[3:]
        g = PLANT.gravity(q)
        # Split G into exo and human parts: with f = 1 the sum is exact.
        u = ctrl.compute(q, qd, q_ref, None, 0.6 * g, 0.4 * g, True, True, now_s=1.0).total_nm
        qdd = np.linalg.solve(PLANT.mass(q), u - PLANT.coriolis(q, qd) @ qd - g)
        return np.concatenate([qd, qdd])

    t_eval = np.linspace(0.0, 4.0, 801)
    sol = solve_ivp(rhs, (0.0, 4.0), np.concatenate([q0, np.zeros(3)]), t_eval=t_eval,
                    rtol=1e-10, atol=1e-12)  # fmt: skip
    assert sol.success
    v = np.array([lyapunov_v(x[:3], x[3:], q_ref, PLANT.mass(x[:3]), kp) for x in sol.y.T])
    assert np.all(np.diff(v) <= 1e-9 * v[0])
    assert v[-1] < 1e-3 * v[0]
    # dV/dt matches Eq. 30 along the trajectory.
    vdot_num = np.gradient(v, t_eval)
    vdot = np.array([lyapunov_v_dot(x[3:], kd) for x in sol.y.T])
    np.testing.assert_allclose(vdot_num[5:-5], vdot[5:-5], atol=2e-3 * np.abs(vdot).max())


def test_v_not_guaranteed_without_full_compensation():
    """Sanity check of the test: with f = 0 the equilibrium moves and V(end) stays > 0."""
    ctrl = make_controller(human_gravity_fraction=0.0, pd_ramp_s=1e-3)
    settle_ramp(ctrl)
    kp = np.array(PAPER_KP_NM_PER_RAD)
    q_ref = np.radians([20.0, -40.0, 10.0])

    def rhs(_t, x):
        q, qd = x[:3], x[3:]
        g = PLANT.gravity(q)
        u = ctrl.compute(q, qd, q_ref, None, 0.6 * g, 0.4 * g, True, True, now_s=1.0).total_nm
        qdd = np.linalg.solve(PLANT.mass(q), u - PLANT.coriolis(q, qd) @ qd - g)
        return np.concatenate([qd, qdd])

    sol = solve_ivp(rhs, (0.0, 4.0), np.zeros(6), rtol=1e-9, atol=1e-12)
    x = sol.y[:, -1]
    assert lyapunov_v(x[:3], x[3:], q_ref, PLANT.mass(x[:3]), kp) > 1e-3


class SplitGravity:
    """A closed-form GravityModel: PLANT's gravity, 70 % exoskeleton, 30 % child."""

    def gravity_parts(self, q_rad):
        g = PLANT.gravity(q_rad)
        return 0.7 * g, 0.3 * g


def test_compute_with_model_matches_compute():
    ctrl_a, ctrl_b = (
        make_controller(human_gravity_fraction=0.5),
        make_controller(human_gravity_fraction=0.5),
    )
    q, qd, q_ref = np.array([0.3, -0.5, 0.1]), np.array([0.1, 0.2, -0.1]), np.zeros(3)
    g = PLANT.gravity(q)
    for t in (0.0, 0.2, 1.0):
        a = ctrl_a.compute_with_model(q, qd, q_ref, None, SplitGravity(), True, True, now_s=t)
        b = ctrl_b.compute(q, qd, q_ref, None, 0.7 * g, 0.3 * g, True, True, now_s=t)
        np.testing.assert_allclose(a.total_nm, b.total_nm)
    np.testing.assert_allclose(a.gravity_nm, 0.7 * g + 0.5 * 0.3 * g)
    stale = ctrl_a.compute_with_model(None, None, q_ref, None, SplitGravity(), False, True,
                                      now_s=1.1)  # fmt: skip
    assert stale.status is ControlStatus.STATE_STALE
    np.testing.assert_allclose(stale.total_nm, a.gravity_nm)
    with pytest.raises(ControlError):
        ctrl_a.compute_with_model([0, np.nan, 0], qd, q_ref, None, SplitGravity(), True, True,
                                  now_s=1.2)  # fmt: skip


def test_update_limits_applies_at_once():
    ctrl = make_controller()
    settle_ramp(ctrl)
    z = np.zeros(3)
    ctrl.update_limits(TorqueLimits.from_values([1.0, 2.0, 3.0]))
    out = ctrl.compute(z, z, np.ones(3), None, z, z, True, True, now_s=1.0)
    np.testing.assert_allclose(out.total_nm, [1.0, 2.0, 3.0])
    assert out.saturated.all()
    np.testing.assert_array_equal(ctrl.config.torque_limits.max_torque_nm, [1.0, 2.0, 3.0])


def test_human_gravity_fraction_change_is_blended():
    dt, ramp = 1e-3, 0.1
    ctrl = make_controller(human_gravity_fraction=1.0, pd_ramp_s=ramp)
    z, g_exo, g_human = np.zeros(3), np.array([2.0, 1.0, 0.2]), np.array([10.0, 4.0, 1.0])
    ctrl.compute(z, z, None, None, g_exo, g_human, True, False, now_s=0.0)
    for bad in (-0.1, 1.1, math.nan):
        result = ctrl.set_human_gravity_fraction(bad)
        assert not result.ok and "human_gravity_fraction" in result.reason
    assert ctrl.config.human_gravity_fraction == 1.0
    assert ctrl.set_human_gravity_fraction(0.2).ok
    totals = [
        ctrl.compute(z, z, None, None, g_exo, g_human, True, False, now_s=k * dt).total_nm
        for k in range(1, 300)
    ]
    steps = np.abs(np.diff(np.array(totals), axis=0))
    assert np.all(steps <= 0.8 * g_human * dt / ramp * (1 + 1e-6))
    np.testing.assert_allclose(totals[-1], g_exo + 0.2 * g_human)
    assert ctrl.human_gravity_fraction == 0.2


def test_reference_limits_refuse_what_the_supervisor_never_sends():
    """A reference beyond the range of motion (by more than rounding) or faster than the
    joint is refused with the joint and the numbers; one inside is accepted."""
    from exo_control.impedance import REFERENCE_ROM_TOLERANCE_RAD, ReferenceLimits

    limits = ReferenceLimits(
        ("hip", "knee", "ankle"),
        np.radians([-30.0, -120.0, -45.0]),
        np.radians([90.0, 0.0, 30.0]),
        np.radians([300.0, 720.0, 600.0]),
    )
    zero = np.zeros(3)
    assert limits.problem(np.radians([90.0, -120.0, 0.0]), zero) == ""  # at the limits
    at_edge = np.array([0.0, REFERENCE_ROM_TOLERANCE_RAD / 2, 0.0])
    assert limits.problem(at_edge, zero) == ""  # rounding past the edge
    msg = limits.problem(np.array([0.0, 1e-4, 0.0]), zero)
    assert msg.startswith("knee position 0.0 deg outside the range of motion [-120.0, 0.0]")
    assert "hip position 5729578" in limits.problem(np.array([1e5, 0.0, 0.0]), zero)
    fast = np.radians([0.0, 0.0, 601.0])
    assert limits.problem(zero, fast) == "ankle velocity 601 deg/s above the joint's 600 deg/s"
    assert limits.problem(np.array([np.nan, 0, 0]), zero) == "non-finite position or velocity"
    assert limits.problem(zero, np.array([0, np.inf, 0])) == "non-finite position or velocity"
