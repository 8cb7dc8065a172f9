"""Unit tests of exo_sim.plant: identities and behaviour of the simulated leg.

The leg models here are built in the test (a pinocchio 3-link planar pendulum and a
closed-form 1-DOF pendulum), so the plant is tested against its DynamicsModel protocol
only, not against exo_control's LegModel.
"""

from __future__ import annotations

import array
import math
import re

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import pytest

from exo_sim.errors import (
    CommandRejected,
    IntegrationError,
    SimConfigError,
    SimError,
    StateError,
)
from exo_sim.plant import (
    JOINT_NAMES,
    TABLE2_TORQUE_MAX_NM,
    DynamicsModel,
    Integrator,
    JointLimits,
    PinocchioDynamics,
    PlantConfig,
    SimulatedLeg,
    StopContact,
    paper_joint_limits,
    td_child_peak_torque_nm,
    validate_command,
)

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.81

# Child-safe caps used by most tests: above the test leg's gravity torques.
CAPS_NM = (40.0, 60.0, 20.0)


class PinocchioLeg:
    """Planar 3-link pendulum about z, hanging along -y at q = 0 (CONVENTIONS frames).

    Link lengths of docs/PAPERS.md (0.3011, 0.320201, 0.235) m, child-sized masses.
    """

    LENGTHS_M = (0.3011, 0.320201, 0.235)
    MASSES_KG = (2.4, 1.3, 0.6)

    def __init__(self) -> None:
        model = pin.Model()
        parent = 0
        for i, name in enumerate(JOINT_NAMES):
            offset_m = self.LENGTHS_M[i - 1] if i else 0.0
            placement = pin.SE3(np.eye(3), np.array([0.0, -offset_m, 0.0]))
            joint_id = model.addJoint(parent, pin.JointModelRZ(), placement, name)
            length_m, mass_kg = self.LENGTHS_M[i], self.MASSES_KG[i]
            izz = mass_kg * length_m**2 / 12.0
            inertia = pin.Inertia(
                mass_kg, np.array([0.0, -length_m / 2.0, 0.0]), np.diag([izz, izz, izz])
            )
            model.appendBodyToJoint(joint_id, inertia, pin.SE3.Identity())
            parent = joint_id
        model.gravity.linear[:] = (0.0, -G_M_S2, 0.0)
        self.model = model
        self.data = model.createData()

    def forward_dynamics(self, q: FloatArray, qd: FloatArray, tau: FloatArray, /) -> FloatArray:
        result: FloatArray = pin.aba(self.model, self.data, q, qd, tau)
        return result

    def gravity(self, q: FloatArray) -> FloatArray:
        result: FloatArray = pin.computeGeneralizedGravity(self.model, self.data, q)
        return result

    def energy_j(self, q: FloatArray, qd: FloatArray) -> float:
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, qd)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic + potential)


class Pendulum1Dof:
    """Point mass m at distance l on a massless rod: ml² qdd + mgl sin(q) = tau."""

    def __init__(self, mass_kg: float = 1.0, length_m: float = 0.3, g_m_s2: float = G_M_S2):
        self.mass_kg = mass_kg
        self.length_m = length_m
        self.g_m_s2 = g_m_s2
        self.poison: float | None = None

    def forward_dynamics(self, q: FloatArray, qd: FloatArray, tau: FloatArray, /) -> FloatArray:
        ml = self.mass_kg * self.length_m
        qdd = (tau - ml * self.g_m_s2 * np.sin(q)) / (ml * self.length_m)
        if self.poison is not None:
            qdd = qdd + self.poison
        return qdd


def wide_limits(n: int, torque_max_nm: float = 1e3) -> tuple[JointLimits, ...]:
    """Limits that never act: for identities of the free dynamics."""
    return tuple(JointLimits(-100.0, 100.0, 1e3, torque_max_nm) for _ in range(n))


def one_dof_config(**kwargs: object) -> PlantConfig:
    limits = kwargs.pop("limits", (JointLimits(-0.5, 0.5, 1e3, 1e4),))
    return PlantConfig(("knee",), limits, **kwargs)  # type: ignore[arg-type]


def test_protocol_is_satisfied_by_the_test_models() -> None:
    models: list[DynamicsModel] = [PinocchioLeg(), Pendulum1Dof()]
    assert len(models) == 2


def test_pinocchio_adapter_matches_aba() -> None:
    leg = PinocchioLeg()
    adapter = PinocchioDynamics(leg.model)
    assert adapter.n_joints == 3
    config = PlantConfig(JOINT_NAMES, paper_joint_limits(CAPS_NM))
    q0 = np.radians([20.0, -40.0, 10.0])
    a = SimulatedLeg(adapter, config, q0).step([1.0, -2.0, 0.5])
    b = SimulatedLeg(leg, config, q0).step([1.0, -2.0, 0.5])
    np.testing.assert_array_equal(a.q_rad, b.q_rad)
    np.testing.assert_array_equal(a.qd_rad_s, b.qd_rad_s)
    with pytest.raises(SimConfigError, match="nq == nv"):
        PinocchioDynamics(pin.Model())


# --- Identities of the free dynamics -------------------------------------------------


@pytest.mark.parametrize(
    ("integrator", "tolerance"),
    [(Integrator.RK4, 1e-11), (Integrator.SEMI_IMPLICIT_EULER, 2e-3)],
)
def test_unactuated_plant_conserves_energy(integrator: Integrator, tolerance: float) -> None:
    leg = PinocchioLeg()
    config = PlantConfig(JOINT_NAMES, wide_limits(3), integrator=integrator)
    q0 = np.array([0.8, -0.6, 0.4])
    qd0 = np.array([1.0, -2.0, 3.0])
    plant = SimulatedLeg(leg, config, q0, qd0)
    e0_j = leg.energy_j(q0, qd0)
    # Scale: the swing's energy above the hanging rest posture.
    scale_j = e0_j - leg.energy_j(np.zeros(3), np.zeros(3))
    worst = 0.0
    for _ in range(1000):
        result = plant.step(np.zeros(3))
        assert not result.has_events()
        worst = max(worst, abs(leg.energy_j(result.q_rad, result.qd_rad_s) - e0_j))
    assert worst / scale_j < tolerance
    assert plant.t_s == pytest.approx(1.0, abs=1e-12)


def test_small_oscillation_matches_closed_form() -> None:
    # Linearised pendulum: q(t) = A cos(w t), w = sqrt(g / l).
    pendulum = Pendulum1Dof(length_m=0.3)
    amplitude_rad = 1e-4
    plant = SimulatedLeg(pendulum, one_dof_config(), [amplitude_rad])
    omega = math.sqrt(G_M_S2 / 0.3)
    for _ in range(500):
        result = plant.step([0.0])
    expected = amplitude_rad * math.cos(omega * result.t_s)
    # Nonlinearity error ~ A³/16 relative: far below this bound; integrator error negligible.
    assert result.q_rad[0] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(
    "q_deg", [(0.0, 0.0, 0.0), (20.0, -40.0, 10.0), (-10.0, -5.0, -5.0), (80.0, -110.0, 25.0)]
)
def test_gravity_torque_keeps_posture_static(q_deg: tuple[float, float, float]) -> None:
    leg = PinocchioLeg()
    q0 = np.radians(q_deg)
    plant = SimulatedLeg(leg, PlantConfig(JOINT_NAMES, paper_joint_limits(CAPS_NM)), q0)
    tau_g = leg.gravity(q0)
    np.testing.assert_allclose(leg.forward_dynamics(q0, np.zeros(3), tau_g), 0.0, atol=1e-10)
    for _ in range(200):
        result = plant.step(tau_g)
    np.testing.assert_allclose(result.q_rad, q0, atol=1e-11)
    np.testing.assert_allclose(result.qd_rad_s, 0.0, atol=1e-9)
    np.testing.assert_array_equal(result.tau_applied_nm, tau_g)
    assert not result.has_events()


# --- Limits ------------------------------------------------------------------------------


def test_paper_limits_take_min_of_table2_and_child_cap() -> None:
    limits = paper_joint_limits((200.0, 15.0, 36.0))
    assert [lim.torque_max_nm for lim in limits] == [TABLE2_TORQUE_MAX_NM["hip"], 15.0, 36.0]
    assert limits[1].q_min_rad == pytest.approx(math.radians(-120.0))
    assert limits[1].q_max_rad == 0.0
    assert limits[1].velocity_max_rad_s == pytest.approx(math.radians(720.0))
    assert td_child_peak_torque_nm(30.0) == pytest.approx((21.0, 15.0, 36.0))


def test_torque_saturation_clips_and_reports() -> None:
    leg = PinocchioLeg()
    q0 = np.radians([20.0, -40.0, 10.0])
    config = PlantConfig(JOINT_NAMES, paper_joint_limits(CAPS_NM))
    plant = SimulatedLeg(leg, config, q0)
    result = plant.step([100.0, -1.0, -100.0])
    np.testing.assert_array_equal(result.tau_applied_nm, [40.0, -1.0, -20.0])
    assert result.torque_saturated == (True, False, True)
    assert "torque saturated: hip, ankle" in result.describe_events(JOINT_NAMES)
    # Identity: a saturated command acts exactly like a command at the bound.
    reference = SimulatedLeg(leg, config, q0)
    expected = reference.step([40.0, -1.0, -20.0])
    np.testing.assert_array_equal(result.q_rad, expected.q_rad)
    np.testing.assert_array_equal(result.qd_rad_s, expected.qd_rad_s)
    assert expected.torque_saturated == (False, False, False)


def test_speed_clamp_limits_velocity_and_reports() -> None:
    v_max = 0.5
    config = one_dof_config(limits=(JointLimits(-10.0, 10.0, v_max, 100.0),))
    plant = SimulatedLeg(Pendulum1Dof(g_m_s2=0.0), config)
    q_prev = 0.0
    limited = []
    for _ in range(100):
        result = plant.step([50.0])
        assert abs(result.qd_rad_s[0]) <= v_max
        assert result.q_rad[0] - q_prev <= v_max * config.dt_s + 1e-15
        q_prev = result.q_rad[0]
        limited.append(result.speed_limited[0])
    assert result.qd_rad_s[0] == v_max
    assert limited[0] and limited[-1]
    assert "speed limited: knee" in result.describe_events(("knee",))


def test_hard_stop_holds_at_limit_and_never_overshoots() -> None:
    q_max = 0.5
    plant = SimulatedLeg(Pendulum1Dof(), one_dof_config(), [0.0])
    touched = False
    for _ in range(300):
        result = plant.step([1e4])  # torque bound 1e4 N·m: no saturation, huge push
        assert -0.5 <= result.q_rad[0] <= q_max
        if result.stop_contact[0] is StopContact.UPPER:
            touched = True
            assert result.q_rad[0] == q_max
            assert result.qd_rad_s[0] == 0.0  # inelastic: the outward velocity is gone
    assert touched
    assert result.q_rad[0] == q_max and result.qd_rad_s[0] == 0.0
    # Pulling back leaves the stop at once, and the other stop holds too.
    result = plant.step([-1e4])
    assert result.q_rad[0] < q_max
    for _ in range(300):
        result = plant.step([-1e4])
        assert -0.5 <= result.q_rad[0] <= q_max
    assert result.stop_contact == (StopContact.LOWER,)
    assert result.q_rad[0] == -0.5


def test_knee_stop_holds_full_extension_on_the_3_link_leg() -> None:
    leg = PinocchioLeg()
    config = PlantConfig(JOINT_NAMES, paper_joint_limits((150.0, 70.0, 168.0)))
    limits = config.limits
    plant = SimulatedLeg(leg, config, np.radians([30.0, -5.0, 0.0]))
    for _ in range(300):
        result = plant.step([0.0, 70.0, 0.0])  # knee extension torque into its 0 rad stop
        for i, lim in enumerate(limits):
            assert lim.q_min_rad <= result.q_rad[i] <= lim.q_max_rad
    assert result.q_rad[1] == 0.0
    assert result.stop_contact[1] is StopContact.UPPER
    assert "knee (upper)" in result.describe_events(JOINT_NAMES)


def test_stop_restitution_bounces_back() -> None:
    config = one_dof_config(stop_restitution=0.5)
    # No gravity, no torque: the joint coasts at 1 rad/s into the stop 0.5 mrad away.
    plant = SimulatedLeg(Pendulum1Dof(g_m_s2=0.0), config, [0.4995], [1.0])
    result = plant.step([0.0])
    assert result.stop_contact == (StopContact.UPPER,)
    assert result.qd_rad_s[0] == pytest.approx(-0.5)
    assert result.q_rad[0] < 0.5


# --- Command validation ------------------------------------------------------------------


def test_validate_command_maps_any_order_to_model_order() -> None:
    tau = validate_command(["ankle", "hip", "knee"], [3.0, 1.0, 2.0], JOINT_NAMES)
    np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0])
    efforts = array.array("d", [1.0, 2.0, 3.0])  # what rclpy hands over in JointState
    same_order = validate_command(list(JOINT_NAMES), efforts, JOINT_NAMES)
    np.testing.assert_array_equal(same_order, [1.0, 2.0, 3.0])
    efforts_np = np.array([1.0, 2.0, 3.0])
    copy = validate_command(list(JOINT_NAMES), efforts_np, JOINT_NAMES)
    copy[0] = 99.0
    assert efforts_np[0] == 1.0


@pytest.mark.parametrize(
    ("names", "efforts", "reason"),
    [
        (["hip", "knee"], [1.0, 2.0, 3.0], "2 joint names but 3 efforts"),
        (["hip", "knee", "ankle"], [1.0, 2.0], "3 joint names but 2 efforts"),
        (["hip", "hip", "ankle"], [1.0, 2.0, 3.0], "duplicate joint names ['hip']"),
        (["hip", "knee", "toe"], [1.0, 2.0, 3.0], "unknown joint names ['toe']"),
        (["hip", "knee"], [1.0, 2.0], "missing joint names ['ankle']"),
        ([], [], "missing joint names ['hip', 'knee', 'ankle']"),
        (["hip", "knee", "ankle"], [1.0, math.nan, 3.0], "effort[1] for 'knee' is nan"),
        (["ankle", "hip", "knee"], [math.inf, 0.0, 0.0], "effort[0] for 'ankle' is inf"),
        (["hip", "knee", "ankle"], [0.0, 0.0, -math.inf], "effort[2] for 'ankle' is -inf"),
        (["hip", "knee", "ankle"], ["a", 2.0, 3.0], "efforts are not numbers"),
        (["hip", "knee", "ankle"], [[1.0], [2.0], [3.0]], "efforts must be a flat list"),
        (["hip", 7, "ankle"], [1.0, 2.0, 3.0], "name[1] is not a string"),
    ],
)
def test_validate_command_rejects_with_specific_reason(
    names: list[str], efforts: list[float], reason: str
) -> None:
    with pytest.raises(CommandRejected) as excinfo:
        validate_command(names, efforts, JOINT_NAMES)
    assert reason in excinfo.value.reason
    assert str(excinfo.value) == excinfo.value.reason
    assert isinstance(excinfo.value, SimError)


# --- Non-finite inputs and states --------------------------------------------------------


@pytest.mark.parametrize(
    ("tau", "reason"),
    [
        ([math.nan, 0.0, 0.0], "effort[0] for 'hip' is nan"),
        ([0.0, 0.0, math.inf], "effort[2] for 'ankle' is inf"),
        ([0.0, 0.0], "shape (2,)"),
    ],
)
def test_step_rejects_non_finite_or_malformed_torque(tau: list[float], reason: str) -> None:
    plant = SimulatedLeg(PinocchioLeg(), PlantConfig(JOINT_NAMES, paper_joint_limits(CAPS_NM)))
    with pytest.raises(CommandRejected, match=re.escape(reason)):
        plant.step(tau)
    assert plant.step_count == 0


@pytest.mark.parametrize("poison", [math.nan, math.inf])
def test_non_finite_dynamics_raise_and_keep_last_good_state(poison: float) -> None:
    # inf is the tricky one: the speed clamp and the stop would turn it into a finite,
    # plausible-looking state if the check came after them.
    pendulum = Pendulum1Dof()
    plant = SimulatedLeg(pendulum, one_dof_config(), [0.2])
    plant.step([0.0])
    q_good, qd_good = plant.q_rad, plant.qd_rad_s
    pendulum.poison = poison
    with pytest.raises(IntegrationError, match="non-finite"), np.errstate(invalid="ignore"):
        plant.step([0.0])
    np.testing.assert_array_equal(plant.q_rad, q_good)
    np.testing.assert_array_equal(plant.qd_rad_s, qd_good)
    with pytest.raises(SimError, match="reset"):
        plant.step([0.0])
    pendulum.poison = None
    plant.reset([0.1])
    assert plant.step([0.0]).step_index == 1


# --- Reset and configuration validation -------------------------------------------------


def test_reset_accepts_the_stops_and_rejects_outside() -> None:
    config = PlantConfig(JOINT_NAMES, paper_joint_limits(CAPS_NM))
    plant = SimulatedLeg(PinocchioLeg(), config)
    plant.reset(np.radians([90.0, -120.0, -45.0]))  # the stops themselves are inside
    plant.reset(np.radians([-30.0, 0.0, 30.0]))
    cases = [
        ((np.radians([0.0, 1.0, 0.0]), None), "q0_rad\\[1\\] for 'knee'"),
        ((np.radians([0.0, 0.0, 31.0]), None), "q0_rad\\[2\\] for 'ankle'"),
        ((None, [0.0, 0.0, 6.0]), "qd0_rad_s\\[2\\] for 'ankle' .* speed"),
        (([0.0, 0.0], None), "shape"),
        (([0.0, math.nan, 0.0], None), "not finite"),
    ]
    for (q0, qd0), message in cases:
        with pytest.raises(StateError, match=message):
            plant.reset(q0, qd0)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: JointLimits(0.5, 0.5, 1.0, 1.0), "below q_max_rad"),
        (lambda: JointLimits(0.0, 1.0, -1.0, 1.0), "velocity_max_rad_s must be positive"),
        (lambda: JointLimits(0.0, 1.0, 1.0, math.nan), "torque_max_nm must be finite"),
        (lambda: JointLimits.from_actuator(0.0, 1.0, 1.0, 70.0, 0.0), "must be positive"),
        (lambda: one_dof_config(dt_s=0.0), "dt_s must be positive"),
        (lambda: one_dof_config(dt_s=1.0000001e-3), "whole number of nanoseconds"),
        (lambda: one_dof_config(substeps=0), "substeps must be at least 1"),
        (lambda: one_dof_config(substeps=2.5), "substeps must be an integer"),
        (lambda: one_dof_config(command_timeout_s=1e-4), "at least one period"),
        (lambda: one_dof_config(stop_restitution=1.0), "stop_restitution"),
        (lambda: PlantConfig(("hip", "knee"), wide_limits(3)), "2 joint_names"),
        (lambda: PlantConfig(("hip", "hip"), wide_limits(2)), "duplicates"),
        (lambda: PlantConfig((), ()), "empty"),
        (lambda: paper_joint_limits((1.0, 2.0)), "needs 3 values"),
        (lambda: td_child_peak_torque_nm(-1.0), "positive"),
    ],
)
def test_config_validation_errors(make: object, message: str) -> None:
    with pytest.raises(SimConfigError, match=message):
        make()  # type: ignore[operator]


class OneAcceleration:
    def forward_dynamics(self, q: FloatArray, qd: FloatArray, tau: FloatArray, /) -> FloatArray:
        return np.zeros(1)


def test_model_of_the_wrong_size_is_refused() -> None:
    with pytest.raises(SimConfigError, match=re.escape("shape (1,), expected (3,)")):
        SimulatedLeg(OneAcceleration(), PlantConfig(JOINT_NAMES, wide_limits(3)))


def test_time_is_step_count_times_period() -> None:
    plant = SimulatedLeg(Pendulum1Dof(), one_dof_config())
    for _ in range(1000):
        result = plant.step([0.0])
    assert result.step_index == 1000
    assert result.t_s == 1.0
    plant.reset()
    assert plant.t_s == 0.0 and plant.step_count == 0
