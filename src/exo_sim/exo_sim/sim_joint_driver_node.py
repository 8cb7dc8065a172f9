"""`ros2 run exo_sim sim_joint_driver`: the simulated joint driver.

A thin shell around `exo_sim.plant.SimulatedLeg` (the rigid-body dynamics of the coupled
child + exoskeleton leg from the robot file, Eq. 20 of the single-leg paper) with the
actuator limits of Table 2 and the range of motion of Section 2.1 as hard stops.

Two modes (parameter `control_mode`, read-only):

- `lockstep`: simulated time, published on /clock. Each period publishes the state and
  waits for the torque command computed from it (matched by `state_stamp`) before it
  integrates one period, so a run does not depend on the machine's speed. If no command
  comes within `lockstep_command_wait_s` of wall time the period is integrated with zero
  torque (as a drive whose commands stopped) and counted as missing.
- `realtime`: wall clock. A worker thread integrates one period every `control_period_s`
  with the newest valid command; a command that was not computed from the previous
  state within the period is counted late, and a streak of misses is a latched safety
  fault (zero torque, ERROR diagnostic) until `/exo/driver/clear_fault`.

Topics: publishes /exo/joint_states (sensor_msgs/JointState: position rad, velocity
rad/s, effort = applied torque N·m), /clock (lockstep), /diagnostics; subscribes
/exo/joint_torque_command (exo_msgs/JointTorqueCommand). Services:
/exo/driver/reset, /exo/driver/clear_fault (std_srvs/Trigger).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from exo_control import ros_util
from exo_control.errors import ConfigError
from exo_control.leg_model import LegModel, load_robot
from exo_msgs.msg import JointTorqueCommand
from exo_sim.errors import CommandRejected, SimError
from exo_sim.plant import (
    JointLimits,
    PinocchioDynamics,
    PlantConfig,
    SimulatedLeg,
    validate_command,
)
from exo_sim.timing import DeadlineMonitor, DeadlineStatus

NS = 1_000_000_000
#: Wall time between republications of a state nobody answered yet (lockstep start-up).
LOCKSTEP_REPUBLISH_S = 0.1


class SimJointDriver(Node):
    """Simulated joint driver node."""

    def __init__(self) -> None:
        super().__init__("sim_joint_driver")
        d = ros_util.describe
        self.declare_parameter("robot_file", "", d("robot YAML (config/robots)", read_only=True))
        self.declare_parameter("control_mode", "lockstep",
                               d("lockstep or realtime", read_only=True,
                                 constraints="one of: lockstep, realtime"))
        self.declare_parameter("control_period_s", 0.001,
                               d("control period", read_only=True, float_range=(1e-4, 0.02)))
        self.declare_parameter("substeps", 10, d("integration substeps per period",
                                                 read_only=True, int_range=(1, 100)))
        self.declare_parameter("command_timeout_s", 0.01,
                               d("age after which a command is dropped to zero torque",
                                 read_only=True, float_range=(1e-4, 1.0)))
        self.declare_parameter("initial_position_deg", [0.0, 0.0, 0.0],
                               d("posture at start and on reset (hip, knee, ankle)", read_only=True))
        self.declare_parameter("lockstep_command_wait_s", 1.0,
                               d("lockstep: wall time to wait for a command before a "
                                 "zero-torque period", read_only=True, float_range=(0.001, 60.0)))
        self.declare_parameter("deadline_s", 0.001,
                               d("realtime: state-to-command latency bound", read_only=True,
                                 float_range=(1e-5, 0.02)))
        self.declare_parameter("max_consecutive_misses", 5,
                               d("realtime: misses in a row that make a safety fault",
                                 read_only=True, int_range=(0, 1000)))
        self.declare_parameter("max_miss_ratio", 0.01,
                               d("realtime: tolerated share of misses over the window",
                                 read_only=True, float_range=(0.0, 1.0)))
        self.declare_parameter("diagnostics_period_s", 1.0,
                               d("period of /diagnostics", read_only=True, float_range=(0.05, 60.0)))

        mode = str(self.get_parameter("control_mode").value)
        if mode not in ("lockstep", "realtime"):
            raise ConfigError(f"control_mode must be lockstep or realtime, not {mode!r}")
        self.lockstep = mode == "lockstep"
        robot_file = str(self.get_parameter("robot_file").value)
        if not robot_file:
            raise ConfigError("parameter robot_file is required")
        spec = load_robot(robot_file)
        model = LegModel(spec)
        period_s = float(self.get_parameter("control_period_s").value)
        limits = tuple(
            JointLimits.from_actuator(j.position_min_rad, j.position_max_rad,
                                      j.actuator_speed_limit_rad_s, j.actuator_torque_limit_nm,
                                      j.safe_torque_limit_nm)
            for j in spec.joints
        )
        try:
            self.config = PlantConfig(
                joint_names=model.joint_names,
                limits=limits,
                dt_s=period_s,
                substeps=int(self.get_parameter("substeps").value),
                command_timeout_s=float(self.get_parameter("command_timeout_s").value),
            )
            q0 = np.radians(np.asarray(self.get_parameter("initial_position_deg").value, float))
            self.q0 = q0
            self.leg = SimulatedLeg(PinocchioDynamics(model.pinocchio_model), self.config, q0)
        except SimError as exc:
            raise ConfigError(str(exc)) from None
        self.names = list(model.joint_names)
        self.period_ns = self.config.period_ns
        self.monitor = DeadlineMonitor(
            period_s,
            int(self.get_parameter("max_consecutive_misses").value),
            float(self.get_parameter("max_miss_ratio").value),
            window=1000,
            deadline_s=min(float(self.get_parameter("deadline_s").value), period_s),
            latency_capacity=100_000,
        )
        self.wait_s = float(self.get_parameter("lockstep_command_wait_s").value)

        # Shared between the subscription callback and the loop thread.
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._plant_lock = threading.Lock()
        self._cmd_tau = np.zeros(len(self.names))
        self._cmd_state_ns = -1          # state stamp the newest valid command answers
        self._cmd_arrival = -math.inf    # time.monotonic() of its arrival
        self._published_at: dict[int, float] = {}
        self._stop = threading.Event()
        self.rejected = 0
        self.last_reject = ""
        self.missing = 0
        self.zero_torque_periods = 0
        self.events = 0
        self.last_event = ""
        self.fault_reason = ""
        self._t0_wall_ns = time.time_ns()

        self.state_pub = self.create_publisher(JointState, "/exo/joint_states", ros_util.LOOP_QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.lockstep else None
        self.diag_pub = self.create_publisher(ros_util.DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointTorqueCommand, "/exo/joint_torque_command",
                                 self._on_command, ros_util.LOOP_QOS)
        self.create_service(Trigger, "/exo/driver/reset", self._on_reset)
        self.create_service(Trigger, "/exo/driver/clear_fault", self._on_clear_fault)
        self.create_timer(float(self.get_parameter("diagnostics_period_s").value), self._diagnose)
        self._state_msg = JointState(name=self.names)
        self._thread = threading.Thread(target=self._run_loop, name="sim-loop", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"{spec.name}: {mode}, period {period_s * 1e3:.3f} ms, "
            f"{self.config.substeps} substeps, torque limits "
            f"{[round(lim.torque_max_nm, 1) for lim in limits]} N·m")

    # -- time ---------------------------------------------------------------------------

    def _now_ns(self) -> int:
        """Stamp of the current state: simulated time, or wall time in real time."""
        if self.lockstep:
            return self.leg.step_count * self.period_ns
        return time.time_ns()

    # -- subscription: validate and store ------------------------------------------------

    def _on_command(self, msg: JointTorqueCommand) -> None:
        arrival = time.monotonic()
        try:
            tau = validate_command(list(msg.name), list(msg.effort), self.names)
        except CommandRejected as exc:
            self.rejected += 1
            self.last_reject = exc.reason
            self.get_logger().warning(f"rejected torque command: {exc.reason}",
                                      throttle_duration_sec=1.0)
            return
        state_ns = ros_util.stamp_ns(msg.state_stamp)
        with self._cond:
            self._cmd_tau = tau
            self._cmd_state_ns = state_ns
            self._cmd_arrival = arrival
            self._cond.notify_all()

    # -- loops --------------------------------------------------------------------------

    def _publish_state(self, stamp_ns: int, tau_applied: Any) -> None:
        msg = self._state_msg
        msg.header.stamp = ros_util.to_stamp(stamp_ns)
        msg.position = self.leg.q_rad.tolist()
        msg.velocity = self.leg.qd_rad_s.tolist()
        msg.effort = list(map(float, tau_applied))
        with self._lock:
            self._published_at[stamp_ns] = time.monotonic()
            if len(self._published_at) > 64:
                for key in sorted(self._published_at)[:32]:
                    del self._published_at[key]
        if self.clock_pub is not None:
            clock = Clock()
            clock.clock = msg.header.stamp
            self.clock_pub.publish(clock)
        self.state_pub.publish(msg)

    def _step(self, tau: Any) -> Any:
        try:
            with self._plant_lock:
                result = self.leg.step(tau)
        except SimError as exc:
            self._fault(f"integration failed: {exc}")
            return np.zeros(len(self.names))
        if result.has_events():
            self.events += 1
            self.last_event = result.describe_events(self.names)
        return result.tau_applied_nm

    def _fault(self, reason: str) -> None:
        if not self.fault_reason:
            self.fault_reason = reason
            self.get_logger().error(f"safety fault: {reason}; holding zero torque")

    def _run_loop(self) -> None:
        try:
            if self.lockstep:
                self._lockstep_loop()
            else:
                self._realtime_loop()
        except Exception as exc:
            if self._stop.is_set() or not self.context.ok():
                return  # shutting down: the context went away under the loop
            self._fault(f"simulation loop died: {exc!r}")
            raise

    def _lockstep_loop(self) -> None:
        tau_applied: Any = np.zeros(len(self.names))
        started = False  # simulated time stands still until the first command
        while not self._stop.is_set():
            stamp = self._now_ns()
            self._publish_state(stamp, tau_applied)
            answered, tau = self._wait_command(stamp, started)
            if self._stop.is_set():
                return
            started = True
            if not answered or self.fault_reason:
                self.zero_torque_periods += 1
                if not answered:
                    self.missing += 1
                    self.get_logger().warning(
                        f"no command for the state at t={stamp / NS:.3f} s within "
                        f"{self.wait_s:.2f} s; integrating with zero torque",
                        throttle_duration_sec=1.0)
                tau = np.zeros(len(self.names))
            tau_applied = self._step(tau)

    def _wait_command(self, stamp: int, started: bool) -> tuple[bool, Any]:
        """Wait for the command answering the state `stamp` (lockstep).

        Before the first command ever arrives the state is offered again every
        LOCKSTEP_REPUBLISH_S, without limit; afterwards the wait ends after wait_s.
        """
        deadline = time.monotonic() + self.wait_s
        with self._cond:
            while self._cmd_state_ns != stamp and not self._stop.is_set():
                if started:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        break
                    self._cond.wait(remaining)
                elif not self._cond.wait(LOCKSTEP_REPUBLISH_S):
                    self._cond.release()
                    try:
                        self._publish_state(stamp, np.zeros(len(self.names)))
                    finally:
                        self._cond.acquire()
            return self._cmd_state_ns == stamp, self._cmd_tau.copy()

    def _realtime_loop(self) -> None:
        period_s = self.period_ns / NS
        tau_applied: Any = np.zeros(len(self.names))
        next_t = time.monotonic()
        armed = False
        stamp = self._now_ns()
        self._publish_state(stamp, tau_applied)
        while not self._stop.is_set():
            next_t += period_s
            _sleep_until(next_t)
            now = time.monotonic()
            with self._lock:
                answered = self._cmd_state_ns == stamp
                latency = self._cmd_arrival - self._published_at.get(stamp, now) if answered else None
                tau = self._cmd_tau.copy()
                age = now - self._cmd_arrival
            # Deadlines are watched once the controller has answered a first time.
            armed = armed or answered
            status = self.monitor.record(latency) if armed else DeadlineStatus.OK
            if status is DeadlineStatus.FAULT:
                c = self.monitor.counters()
                self._fault(f"control loop missed {c.consecutive_misses} deadlines in a row "
                            f"({c.late} late, {c.missing} missing of {c.periods})")
            if self.fault_reason or age > self.config.command_timeout_s:
                tau = np.zeros(len(self.names))
                self.zero_torque_periods += 1
            tau_applied = self._step(tau)
            if now - next_t > 10 * period_s:  # far behind (machine stalled): resynchronise
                next_t = now
            stamp = self._now_ns()
            self._publish_state(stamp, tau_applied)

    # -- services and diagnostics ---------------------------------------------------------

    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self._plant_lock:
            self.leg.reset(self.q0, np.zeros(len(self.names)))
        res.success, res.message = True, "plant reset to the initial posture"
        return res

    def _on_clear_fault(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        reason = self.fault_reason
        self.monitor.reset()
        self.fault_reason = ""
        res.success = True
        res.message = f"cleared: {reason}" if reason else "no fault"
        return res

    def _diagnose(self) -> None:
        c = self.monitor.counters()
        lat = self.monitor.latency.summary()
        level = ros_util.OK
        message = "running"
        if self.fault_reason:
            level, message = ros_util.ERROR, self.fault_reason
        elif self.missing or self.rejected or c.window_miss_ratio > 0:
            level, message = ros_util.WARN, "commands missing, late or rejected"
        values: dict[str, object] = {
            "mode": "lockstep" if self.lockstep else "realtime",
            "sim_time_s": f"{self.leg.t_s:.3f}",
            "steps": self.leg.step_count,
            "rejected_commands": self.rejected,
            "last_rejection": self.last_reject,
            "missing_commands": self.missing + c.missing,
            "late_commands": c.late,
            "zero_torque_periods": self.zero_torque_periods,
            "limit_events": self.events,
            "last_limit_event": self.last_event,
        }
        if lat is not None:
            values.update(latency_p50_ms=f"{lat.p50_s * 1e3:.3f}",
                          latency_p99_ms=f"{lat.p99_s * 1e3:.3f}",
                          latency_max_ms=f"{lat.max_s * 1e3:.3f}")
        stamp = ros_util.to_stamp(self._now_ns())
        self.diag_pub.publish(ros_util.diagnostic(self, "exo_sim: sim_joint_driver", level,
                                                  message, values, stamp))

    def close(self) -> None:
        """Stop the loop thread."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=2.0)


def _sleep_until(t_monotonic: float) -> None:
    """Sleep to within ~0.1 ms of the target, then spin the rest (sleep is coarse)."""
    remaining = t_monotonic - time.monotonic()
    if remaining > 2e-4:
        time.sleep(remaining - 1.5e-4)
    while time.monotonic() < t_monotonic:
        pass


def main(args: list[str] | None = None) -> int:
    """Entry point of `ros2 run exo_sim sim_joint_driver`."""
    return ros_util.run_node(SimJointDriver, args, config_errors=(ConfigError, SimError))


if __name__ == "__main__":
    import sys

    sys.exit(main())
