"""The joint driver's period loop (exo_core.driver.loop), without ROS and without waiting.

The joints are a recorder of what was applied; the "controller" answers from inside the
publish callback (the loop calls it with no lock held), so a lockstep run of many
periods takes milliseconds; real time runs on a fake clock that `sleep_until` advances.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from exo_core.control.joint_impedance import JointSetpoint, evaluate
from exo_core.driver.loop import DriverLoop, FloatArray, JointsFault, LoopConfig
from exo_core.errors import ConfigError
from exo_core.interfaces import DiagnosticLevel
from exo_core.safety.latch import FaultCode

PERIOD_NS = 1_000_000
N = 3


def config(**changes: Any) -> LoopConfig:
    base = LoopConfig(
        n_joints=N,
        period_ns=PERIOD_NS,
        lockstep=True,
        command_timeout_s=0.05,
        lockstep_command_wait_s=0.05,
        start_gated=False,
        deadline_s=0.0005,
        max_consecutive_misses=5,
        max_miss_ratio=0.5,
        arm_after_periods=3,
        arm_timeout_s=0.5,
        latency_capacity=1000,
        effort_limit_nm=(1e6,) * N,
        republish_s=0.01,
    )
    return dataclasses.replace(base, **changes)


class FakeClock:
    """Monotonic seconds that move only when the loop sleeps (or a test says so)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str) -> None:
        self.lines.append(("info", message))

    def warning(self, message: str) -> None:
        self.lines.append(("warning", message))

    def error(self, message: str) -> None:
        self.lines.append(("error", message))


class Joints:
    """Applies nothing; records each torque; stops the loop after `periods`."""

    def __init__(self, periods: int, realtime_clock: FakeClock | None = None) -> None:
        self.periods = periods
        self.applied: list[FloatArray] = []
        self.loop: DriverLoop | None = None
        self.fail_at: int | None = None
        self._clock = realtime_clock

    def stamp_ns(self) -> int:
        if self._clock is not None:
            return round(self._clock.t * 1e9)
        return len(self.applied) * PERIOD_NS

    def state(self) -> tuple[FloatArray, FloatArray]:
        return np.zeros(N), np.zeros(N)

    def apply(self, tau_nm: FloatArray) -> FloatArray:
        if self.fail_at is not None and len(self.applied) == self.fail_at:
            self.fail_at = None  # fails once: the latch, not the joints, keeps torque off
            raise JointsFault(FaultCode.INTEGRATION, "integration failed: nan")
        self.applied.append(np.array(tau_nm))
        if len(self.applied) >= self.periods and self.loop is not None:
            self.loop.stop()
        return np.array(tau_nm)


def make(
    cfg: LoopConfig,
    periods: int,
    answer: Callable[[DriverLoop, int], None] | None,
    clock: FakeClock | None = None,
) -> tuple[DriverLoop, Joints, Log, list[int]]:
    joints = Joints(periods, clock if not cfg.lockstep else None)
    log = Log()
    published: list[int] = []
    holder: list[DriverLoop] = []

    def publish(stamp_ns: int, _tau: FloatArray) -> None:
        published.append(stamp_ns)
        if answer is not None:
            answer(holder[0], stamp_ns)

    kwargs: dict[str, Any] = {}
    if clock is not None:
        kwargs = {"clock": clock, "sleep_until": clock.sleep_until}
    loop = DriverLoop(cfg, joints, publish, log, **kwargs)
    holder.append(loop)
    joints.loop = loop
    return loop, joints, log, published


def command_for(stamp_ns: int) -> FloatArray:
    """A torque that tells which state it answers."""
    return np.full(N, stamp_ns / PERIOD_NS + 1.0)


def answer_all(loop: DriverLoop, stamp_ns: int) -> None:
    loop.submit(JointSetpoint.torque(command_for(stamp_ns), N), stamp_ns)


def run_in_thread(loop: DriverLoop, timeout_s: float = 10.0) -> None:
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        loop.stop()
        thread.join(2.0)
        pytest.fail("the loop did not end")


def _start_until_latched(loop: DriverLoop, timeout_s: float = 5.0) -> threading.Thread:
    """Start the loop in a thread; return it once a fault latched (or after `timeout_s`)."""
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout_s
    while not loop.latch.active and time.monotonic() < deadline:
        time.sleep(0.001)
    return thread


# -- configuration -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change",
    [
        {"n_joints": 0},
        {"period_ns": 0},
        {"command_timeout_s": float("nan")},
        {"command_timeout_s": 0.0},
        {"deadline_s": -1.0},
        {"max_miss_ratio": 1.5},
        {"lockstep": 1},
        {"max_consecutive_misses": True},
        {"arm_timeout_s": float("inf")},
        {"latency_capacity": 0},
    ],
)
def test_bad_configuration_is_refused(change: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        config(**change)


# -- lockstep ------------------------------------------------------------------------------


def test_lockstep_applies_exactly_the_command_of_each_state() -> None:
    loop, joints, _, published = make(config(), 200, answer_all)
    run_in_thread(loop)
    assert len(joints.applied) == 200
    for i, tau in enumerate(joints.applied):
        np.testing.assert_array_equal(tau, command_for(i * PERIOD_NS))
    assert published[:200] == [i * PERIOD_NS for i in range(200)]
    assert loop.missing == 0 and loop.zero_torque_periods == 0
    assert loop.health().level is DiagnosticLevel.OK


def test_lockstep_missing_command_latches_a_fault_and_time_stops() -> None:
    """A controller that answered and then leaves a state unanswered for the wall-time
    wait is dead: COMMAND_MISSING latches, no torque is applied and time stands still
    (the state is offered again) until clear_fault; then the loop goes on."""

    def answer_but_the_fifth(loop: DriverLoop, stamp_ns: int) -> None:
        # The controller leaves the state at 5 ms unanswered, then comes back (answering
        # also the states offered while the fault is latched, as a live controller does).
        if stamp_ns != 5 * PERIOD_NS or loop.latch.count:
            answer_all(loop, stamp_ns)

    loop, joints, log, published = make(config(), 8, answer_but_the_fifth)
    thread = _start_until_latched(loop)
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.COMMAND_MISSING
    assert "t=0.005 s" in fault.reason
    time.sleep(0.05)  # several republish periods while latched
    assert len(joints.applied) == 5  # nothing applied for the unanswered state
    assert set(published[5:]) == {5 * PERIOD_NS}  # offered again, time stood still
    assert loop.health().level is DiagnosticLevel.ERROR
    assert any(level == "error" and "command_missing" in m for level, m in log.lines)
    assert loop.clear_fault() is not None
    thread.join(5.0)
    assert not thread.is_alive()
    assert len(joints.applied) == 8
    np.testing.assert_array_equal(joints.applied[5], command_for(5 * PERIOD_NS))
    assert loop.missing == 1 and loop.latch.count == 1


def test_lockstep_waits_without_limit_for_the_first_command() -> None:
    """Before the first answer the state is offered again (manual start), nothing applied."""
    offers: list[int] = []

    def answer_after_three_offers(loop: DriverLoop, stamp_ns: int) -> None:
        offers.append(stamp_ns)
        if len(offers) >= 4:
            answer_all(loop, stamp_ns)

    loop, joints, _, _ = make(config(lockstep_command_wait_s=0.01), 3, answer_after_three_offers)
    run_in_thread(loop)
    assert offers[:4] == [0, 0, 0, 0]  # 3 unanswered offers of the first state
    assert loop.missing == 0
    np.testing.assert_array_equal(joints.applied[0], command_for(0))


def test_closed_gate_stops_time_until_it_opens() -> None:
    loop, joints, _, published = make(config(start_gated=True), 5, answer_all)
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    thread.join(0.1)
    assert published == [] and joints.applied == [] and not loop.gate_open
    assert loop.set_gate(True) is False
    thread.join(5.0)
    assert not thread.is_alive()
    assert len(joints.applied) == 5


def test_joints_fault_latches_and_no_period_is_applied_after_it() -> None:
    loop, joints, log, _ = make(config(), 10_000, answer_all)
    joints.fail_at = 4
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    deadline = 5.0
    while loop.latch.fault is None and deadline > 0:
        thread.join(0.01)
        deadline -= 0.01
    thread.join(0.1)  # a latched lockstep loop offers its state; it applies nothing
    loop.stop()
    thread.join(2.0)
    assert len(joints.applied) == 4
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.INTEGRATION
    assert loop.health().level is DiagnosticLevel.ERROR
    assert sum(1 for level, _ in log.lines if level == "error") == 1
    summary = loop.timing_summary()
    assert summary["fault_code"] == "integration_failed"
    assert [f["code"] for f in summary["faults"]] == ["integration_failed"]  # type: ignore[attr-defined]


def test_a_loop_that_raises_latches_loop_died_and_reraises() -> None:
    def explode(_loop: DriverLoop, _stamp: int) -> None:
        raise RuntimeError("publisher gone")

    loop, _, _, _ = make(config(), 5, explode)
    with pytest.raises(RuntimeError):
        loop.run()
    assert loop.latch.fault is not None and loop.latch.fault.code is FaultCode.LOOP_DIED


# -- real time -----------------------------------------------------------------------------


def realtime(**changes: Any) -> LoopConfig:
    return config(**{"lockstep": False, "deadline_s": 0.0025, **changes})


def test_realtime_fresh_setpoints_are_applied_and_arm_the_watch() -> None:
    clock = FakeClock()
    loop, joints, log, published = make(realtime(), 50, _answer_rt(), clock)
    loop.run()
    assert len(joints.applied) == 50
    # Each period applies the command of the state published before it, one period old.
    for i, tau in enumerate(joints.applied):
        np.testing.assert_array_equal(tau, _rt_command(published[i]))
    c = loop.monitor.counters()
    assert c.on_time == c.periods == 50 - 3 + 1  # armed at the 3rd fresh period
    ages = loop.report.ages.samples_s()
    np.testing.assert_allclose(ages, 0.001, atol=1e-9)
    assert any("armed after 3 periods" in m for _, m in log.lines)
    assert loop.health().level is DiagnosticLevel.OK
    summary = loop.timing_summary()
    assert summary["started_within_0_1ms_share"] == 1.0 and summary["skipped_periods"] == 0


def _rt_command(stamp_ns: int) -> FloatArray:
    """A non-zero torque that tells which state it answers."""
    return np.full(N, float((stamp_ns // PERIOD_NS) % 1000 + 1))


def _answer_rt(skip_from: int | None = None) -> Callable[[DriverLoop, int], None]:
    count = [0]

    def answer(loop: DriverLoop, stamp_ns: int) -> None:
        count[0] += 1
        if skip_from is None or count[0] < skip_from:
            loop.submit(JointSetpoint.torque(_rt_command(stamp_ns), N), stamp_ns)

    return answer


def test_realtime_late_setpoint_streak_latches_a_fault_and_zero_torque() -> None:
    clock = FakeClock()
    # Answers stop after the 20th state (published at 100.019 s): at period p the setpoint
    # is p - 19 ms old, late from 3 ms (p = 22); the 6th late period in a row (> 5) faults.
    loop, joints, _, _ = make(realtime(command_timeout_s=1.0), 40, _answer_rt(21), clock)
    loop.run()
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.DEADLINE_STREAK
    assert "for 6 periods in a row" in fault.reason
    first_zero = next(i for i, tau in enumerate(joints.applied) if not tau.any())
    assert first_zero == 26  # periods 20..26 keep the last setpoint
    assert all(not tau.any() for tau in joints.applied[first_zero:])
    assert loop.health().level is DiagnosticLevel.ERROR
    cleared = loop.clear_fault()
    assert cleared is not None and cleared.code is FaultCode.DEADLINE_STREAK
    assert loop.latch.fault is None and loop.monitor.counters().periods == 0


def test_realtime_expired_setpoint_is_a_fault_and_never_applied() -> None:
    clock = FakeClock()
    # 50 ms timeout: answers stop after state 10 (published at 100.009 s).
    loop, joints, _, _ = make(realtime(max_consecutive_misses=1000), 80, _answer_rt(11), clock)
    loop.run()
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.SETPOINT_EXPIRED
    applied_nonzero = [i for i, tau in enumerate(joints.applied) if tau.any()]
    assert max(applied_nonzero) <= 9 + 50
    assert all(not tau.any() for tau in joints.applied[60:])


def test_realtime_setpoints_that_never_stay_fresh_are_a_fault() -> None:
    clock = FakeClock()

    def every_fourth(loop: DriverLoop, stamp_ns: int) -> None:
        if (stamp_ns // PERIOD_NS) % 4 == 0:
            loop.submit(JointSetpoint.torque(_rt_command(stamp_ns), N), stamp_ns)

    # Ages 1, 2, 3, 4 ms against a 2.5 ms timeout: fresh two periods in a row at most.
    cfg = realtime(command_timeout_s=0.0025, deadline_s=0.002, arm_timeout_s=0.1)
    loop, _, _, _ = make(cfg, 300, every_fourth, clock)
    loop.run()
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.LOOP_NEVER_CLOSED
    assert fault.at_s == pytest.approx(100.0 + 0.101, abs=0.004)
    assert not loop.monitor.counters().periods  # never armed


def test_commands_for_unknown_or_older_states_are_refused() -> None:
    """A second publisher or a late duplicate never displaces the setpoint in force."""
    clock = FakeClock()
    loop, _, _, published = make(realtime(), 5, None, clock)
    loop._publish(1_000, np.zeros(N))  # two states, as the loop publishes them
    loop._publish(2_000, np.zeros(N))
    assert loop.submit(JointSetpoint.torque(np.ones(N), N), 2_000)
    assert not loop.submit(JointSetpoint.torque(np.full(N, 9.0), N), 1_000)
    assert "older than the one in force" in loop.last_reject
    assert not loop.submit(JointSetpoint.torque(np.full(N, 9.0), N), 10**18)
    assert "did not publish" in loop.last_reject
    assert loop.rejected == 2
    assert published == [1_000, 2_000]


# -- the joint-level law -------------------------------------------------------------------


class StateJoints(Joints):
    """Joints at a fixed, non-zero state."""

    Q = np.array([0.1, -0.2, 0.3])
    QD = np.array([0.5, 0.0, -1.0])

    def state(self) -> tuple[FloatArray, FloatArray]:
        return self.Q, self.QD


def impedance_setpoint() -> JointSetpoint:
    return JointSetpoint.checked(
        [0.2, -0.1, 0.0], [0.0, 0.1, 0.0], [80.0, 80.0, 50.0], [12.0, 12.0, 2.0],
        [1.0, 2.0, 3.0], [100.0, 100.0, 5.0], N,
    )  # fmt: skip


def test_lockstep_evaluates_the_setpoint_on_the_state_it_answers() -> None:
    sp = impedance_setpoint()
    joints = StateJoints(3)
    loop = DriverLoop(
        config(effort_limit_nm=(50.0, 50.0, 50.0)),
        joints,
        lambda stamp, _tau: loop.submit(sp, stamp),
        Log(),
    )
    joints.loop = loop
    run_in_thread(loop)
    expected = evaluate(sp, StateJoints.Q, StateJoints.QD, np.full(N, 50.0)).total_nm
    assert len(joints.applied) == 3
    for tau in joints.applied:
        np.testing.assert_array_equal(tau, expected)
    assert expected[2] == -5.0  # the command's own limit, below the joints' 50 N·m


def test_realtime_setpoint_stiffness_ramps_out_with_age() -> None:
    """Answers stop: the last setpoint's stiffness ramps out from hold to timeout."""
    clock = FakeClock()
    sp = impedance_setpoint()
    count = [0]

    def answer_first_ten(loop: DriverLoop, stamp_ns: int) -> None:
        count[0] += 1
        if count[0] <= 10:
            loop.submit(sp, stamp_ns)

    cfg = realtime(command_timeout_s=0.02, setpoint_hold_s=0.005, max_consecutive_misses=1000)
    joints = StateJoints(40, clock)
    published: list[int] = []
    holder: list[DriverLoop] = []

    def publish(stamp: int, _tau: FloatArray) -> None:
        published.append(stamp)
        answer_first_ten(holder[0], stamp)

    loop = DriverLoop(cfg, joints, publish, Log(), clock=clock, sleep_until=clock.sleep_until)
    holder.append(loop)
    joints.loop = loop
    loop.run()
    rule = cfg.age_rule()
    limit = np.array(cfg.effort_limit_nm)
    arrival = 100.0 + 0.009  # the 10th state, answered at once
    for i, tau in enumerate(joints.applied):
        age = 100.0 + 0.001 * (i + 1) - arrival
        if i < 9 or abs(age - cfg.command_timeout_s) < 1e-9:
            continue  # periods 1..9 use setpoints younger than 1 ms; the timeout is a tie
        if rule.expired(age):
            assert not tau.any(), i
        else:
            expected = evaluate(sp, StateJoints.Q, StateJoints.QD, limit, age_s=age, rule=rule)
            np.testing.assert_allclose(tau, expected.total_nm, atol=1e-9, err_msg=str(i))
    scales = [rule.stiffness_scale(0.001 * k) for k in range(25)]
    assert scales[5] == 1.0 and 0.0 < scales[12] < 1.0 and scales[20] == 0.0


@pytest.mark.parametrize(
    "change",
    [
        {"effort_limit_nm": (1.0, 1.0)},
        {"effort_limit_nm": (1.0, 0.0, 1.0)},
        {"effort_limit_nm": (1.0, float("inf"), 1.0)},
        {"effort_limit_nm": [1.0, 1.0, 1.0]},
        {"setpoint_hold_s": 0.05},  # not below command_timeout_s
    ],
)
def test_bad_limits_and_age_rules_are_refused(change: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        config(**change)


def test_clearing_a_fault_of_a_dead_loop_faults_again_and_never_looks_healthy() -> None:
    """clear_fault with the controller gone: zero torque, WARN, then LOOP_NEVER_CLOSED."""
    clock = FakeClock()
    cfg = realtime(command_timeout_s=0.05, max_consecutive_misses=1000, arm_timeout_s=0.2)
    holder: list[DriverLoop] = []
    cleared_at: list[float] = []
    answered = [0]

    def answer_ten_then_die(stamp_ns: int, _tau: FloatArray) -> None:
        if answered[0] < 10:  # the controller answers ten states, then is gone
            answered[0] += 1
            holder[0].submit(JointSetpoint.torque(np.ones(N), N), stamp_ns)

    class ClearingJoints(Joints):
        """Clears the first expiry fault at once, as an operator would."""

        def apply(self, tau_nm: FloatArray) -> FloatArray:
            loop = holder[0]
            fault = loop.latch.fault
            if fault is not None and fault.code is FaultCode.SETPOINT_EXPIRED and not cleared_at:
                assert loop.clear_fault() is not None
                cleared_at.append(clock.t)
                assert loop.health().level is DiagnosticLevel.WARN  # not "running"
            return super().apply(tau_nm)

    joints = ClearingJoints(600, clock)
    loop = DriverLoop(
        cfg, joints, answer_ten_then_die, Log(), clock=clock, sleep_until=clock.sleep_until
    )
    holder.append(loop)
    joints.loop = loop
    loop.run()
    assert cleared_at, "the dead loop's setpoint expired"
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.LOOP_NEVER_CLOSED
    assert fault.at_s == pytest.approx(cleared_at[0] + 0.2, abs=0.003)
    assert loop.health().level is DiagnosticLevel.ERROR
    assert all(not tau.any() for tau in joints.applied[70:])


# -- joint guard -----------------------------------------------------------------------------


def _guard(**changes: Any) -> Any:
    from exo_core.safety.guard import GuardConfig, JointGuard

    base: dict[str, Any] = {
        "names": ("hip", "knee", "ankle"),
        "position_min_rad": (-0.5,) * N,
        "position_max_rad": (1.5,) * N,
        "velocity_limit_rad_s": (5.0,) * N,
        "torque_rate_limit_nm_per_s": (2000.0,) * N,
        "position_margin_rad": 0.1,
        "period_s": PERIOD_NS / 1e9,
    }
    return JointGuard(GuardConfig(**{**base, **changes}))


class MovableJoints(Joints):
    """Joints whose measured state a test sets."""

    def __init__(self, periods: int) -> None:
        super().__init__(periods)
        self.q = np.zeros(N)
        self.qd = np.zeros(N)

    def state(self) -> tuple[FloatArray, FloatArray]:
        return self.q.copy(), self.qd.copy()


def _guarded(periods: int, answer: Any) -> tuple[DriverLoop, MovableJoints]:
    joints = MovableJoints(periods)
    holder: list[DriverLoop] = []

    def publish(stamp_ns: int, _tau: FloatArray) -> None:
        answer(holder[0], stamp_ns)

    loop = DriverLoop(config(), joints, publish, Log(), guard=_guard())
    holder.append(loop)
    joints.loop = loop
    return loop, joints


def test_guard_rate_limits_the_applied_torque() -> None:
    """A 10 N·m step command reaches the joints at 2 N·m a period (2000 N·m/s at 1 kHz)."""

    def step(loop: DriverLoop, stamp_ns: int) -> None:
        loop.submit(JointSetpoint.torque(np.full(N, 10.0), N), stamp_ns)

    loop, joints = _guarded(8, step)
    run_in_thread(loop)
    applied = np.array(joints.applied)[:, 0]
    np.testing.assert_allclose(applied, [2.0, 4.0, 6.0, 8.0, 10.0, 10.0, 10.0, 10.0])
    assert not loop.latch.active


def test_guard_trip_latches_zero_torque_and_clear_is_refused_while_it_persists() -> None:
    """A joint past its range of motion plus margin latches position_limit at once (zero
    torque, not ramped down); clear_fault is refused while it stays there."""

    def answer(loop: DriverLoop, stamp_ns: int) -> None:
        if stamp_ns == 4 * PERIOD_NS:
            joints.q[1] = 1.5 + 0.1 + 1e-3  # the knee runs past the limit
        loop.submit(JointSetpoint.torque(np.full(N, 1.0), N), stamp_ns)

    loop, joints = _guarded(100, answer)
    thread = _start_until_latched(loop)
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.POSITION_LIMIT, fault
    assert "knee position 91.73 deg is above the limit 91.67 deg" in fault.reason
    assert np.all(joints.applied[4] == 0.0)  # the period that saw it applied nothing
    refusal = loop.clear_refusal()
    assert refusal.startswith("the cause persists: knee position"), refusal
    joints.q[1] = 1.0
    assert loop.clear_refusal() == ""
    assert loop.clear_fault() is not None
    thread.join(5.0)
    assert not thread.is_alive()
    after = np.array(joints.applied[5:8])[:, 0]
    np.testing.assert_allclose(after, [1.0, 1.0, 1.0])  # ramped in from zero (1 <= 2 a period)


def test_guard_nan_state_is_a_fault_not_an_exception() -> None:
    def answer(loop: DriverLoop, stamp_ns: int) -> None:
        if stamp_ns == 2 * PERIOD_NS:
            joints.qd[2] = np.nan
        loop.submit(JointSetpoint.torque(np.ones(N), N), stamp_ns)

    loop, joints = _guarded(100, answer)
    thread = _start_until_latched(loop)
    loop.stop()
    thread.join(5.0)
    fault = loop.latch.fault
    assert fault is not None and fault.code is FaultCode.NON_FINITE_STATE
    assert fault.reason == "ankle velocity is nan"


def test_guard_of_another_joint_count_is_refused() -> None:
    from exo_core.safety.guard import GuardConfig, JointGuard

    two = JointGuard(
        GuardConfig(
            names=("hip", "knee"),
            position_min_rad=(-1.0, -1.0),
            position_max_rad=(1.0, 1.0),
            velocity_limit_rad_s=(5.0, 5.0),
            torque_rate_limit_nm_per_s=(1000.0, 1000.0),
            period_s=0.001,
        )
    )
    with pytest.raises(ConfigError, match="2 joints"):
        DriverLoop(config(), Joints(1), lambda *_: None, Log(), guard=two)
