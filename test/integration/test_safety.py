"""Safety behaviour of the real-time loop: a loop that stops meeting its deadline is a fault.

The driver runs on the wall clock; once the controller has answered, killing it leaves the
states unanswered, which the driver must report as a latched safety fault (ERROR
diagnostic, zero torque), and the supervisor must enter FAULT and stop streaming.
"""

from __future__ import annotations

from typing import Any

import pytest

from exo_control.bringup.process_group import wait_until
from exo_core import interfaces
from exo_core.safety.latch import FaultCode

from .test_nodes import NODES

pytestmark = pytest.mark.integration


def realtime(key: tuple[str, str], **extra: str) -> Any:
    spec = NODES[key]
    params = {**spec.parameters, "control_mode": "realtime", **extra}
    return spec.__class__(**{**spec.__dict__, "parameters": params})


#: A relaxed real-time loop (200 Hz; a setpoint is late beyond 20 ms and expired beyond
#: 0.1 s; a streak fault after 1 s of late setpoints): this test checks the fault, not the
#: speed of a loaded test machine (bench/loop_timing.py measures that). With tight bounds
#: a stall of the loaded CI machine latched the fault before the loop had carried any
#: torque, and the test timed out.
RELAXED = {
    "control_period_s": "0.005",
    "deadline_s": "0.02",
    "command_timeout_s": "0.1",
    "setpoint_hold_s": "0.05",
    "arm_after_periods": "20",
    "max_consecutive_misses": "200",
}


def test_missed_deadlines_are_a_latched_fault(group: Any, probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState

    from exo_core.ros import util as ros_util

    node = probe.node
    diags: list[Any] = []
    states: list[Any] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    node.create_subscription(JointState, "/exo/joint_states", states.append, ros_util.LOOP_QOS)
    driver = realtime(("exo_sim", "sim_joint_driver"), **RELAXED)
    controller = realtime(("exo_control", "impedance_controller"))
    supervisor = NODES[("exo_control", "trajectory_supervisor")]
    for spec in (driver, supervisor, controller):
        group.start(spec)
    for spec in (driver, supervisor, controller):
        wait_until(
            lambda s=spec: not probe.missing(s),
            60.0,
            f"{spec.name} up",
            probe.spin,
            group.check_alive,
        )
    # HOLD (references stream, the loop closes) once the supervisor has seen a state.
    wait_until(
        lambda: probe.call_set_mode(1).success,
        30.0,
        "the supervisor to HOLD",
        probe.spin,
        group.check_alive,
    )

    def driver_status() -> Any:
        for array in reversed(diags):
            for status in array.status:
                if "sim_joint_driver" in status.name:
                    return status
        return None

    def torque_flowing() -> bool:
        return bool(states) and any(abs(e) > 0.01 for e in states[-1].effort)

    wait_until(
        torque_flowing,
        30.0,
        "gravity-compensating torque at the joints",
        probe.spin,
        group.check_alive,
    )
    group.kill("impedance_controller")

    def faulted() -> bool:
        status = driver_status()
        return status is not None and status.level == DiagnosticStatus.ERROR

    wait_until(faulted, 15.0, "the driver's safety fault", probe.spin, group.check_alive)
    status = driver_status()
    values = {kv.key: kv.value for kv in status.values}
    assert values[interfaces.DIAG_ROLE] == interfaces.ROLE_JOINT_DRIVER
    # A streak of misses once the watch is armed; on a loaded machine the loop may not have
    # armed (20 answered periods in a row) before the kill, and then the arming timeout is
    # the fault: either is the latched fault of an unanswered loop.
    code = values[interfaces.DIAG_FAULT_CODE]
    assert code in (
        FaultCode.SETPOINT_EXPIRED.value,
        FaultCode.DEADLINE_STREAK.value,
        FaultCode.LOOP_NEVER_CLOSED.value,
    )
    wait_until(
        lambda: bool(states) and all(e == 0.0 for e in states[-1].effort),
        5.0,
        "zero torque at the joints",
        probe.spin,
        group.check_alive,
    )
    wait_until(
        lambda: probe.last_state is not None and probe.last_state.mode == 4,
        10.0,
        "the supervisor in FAULT",
        probe.spin,
        group.check_alive,
    )
    assert "sim_joint_driver" in probe.last_state.fault_reason
    assert code in probe.last_state.fault_reason
