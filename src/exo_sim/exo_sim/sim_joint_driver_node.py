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

import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from exo_core import interfaces
from exo_core.errors import ConfigError
from exo_core.joints import JointOrder
from exo_core.robot import LegModel, load_robot
from exo_core.ros import params as ros_params
from exo_core.ros import util as ros_util
from exo_core.safety.latch import FaultCode, FaultLatch
from exo_core.safety.timing import DeadlineMonitor, DeadlineStatus, LatencyStats, LatencySummary
from exo_msgs.msg import JointTorqueCommand
from exo_sim.errors import CommandRejected, SimError
from exo_sim.node_params import SIM_JOINT_DRIVER
from exo_sim.plant import (
    JointLimits,
    PinocchioDynamics,
    PlantConfig,
    SimulatedLeg,
    validate_command,
)

NS = 1_000_000_000
#: Latency samples the once-a-second diagnostic summarises (2 s at 1 kHz).
DIAG_LATENCY_SAMPLES = 2000
#: Wall time between republications of a state nobody answered yet (lockstep start-up).
LOCKSTEP_REPUBLISH_S = 0.1
#: Latency bound under which the loop is safe with the paper's gains (docs/PAPERS.md), s;
#: the timing report gives the share of periods answered within it beside the deadline's.
SAFE_LATENCY_S = 0.0005
#: Highest SCHED_FIFO priority the thread-placement parameters accept (Linux: 1..99).
MAX_RT_PRIORITY = 98


class SimJointDriver(Node):
    """Simulated joint driver node."""

    # Timing report (set in _init_timing_report): the state stamp of the last answer
    # counted, and time.monotonic() of the last publication.
    _report_last_answered_ns: int
    _report_last_pub: float

    def __init__(self) -> None:
        super().__init__("sim_joint_driver")
        ros_params.declare(self, SIM_JOINT_DRIVER)
        self._read_timing_parameters()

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
            JointLimits.from_actuator(
                j.position_min_rad,
                j.position_max_rad,
                j.actuator_speed_limit_rad_s,
                j.actuator_torque_limit_nm,
                j.safe_torque_limit_nm,
            )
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
        self.order = JointOrder(self.names)
        self.period_ns = self.config.period_ns
        self.monitor = _StreakCountingMonitor(
            period_s,
            int(self.get_parameter("max_consecutive_misses").value),
            float(self.get_parameter("max_miss_ratio").value),
            window=1000,
            deadline_s=min(float(self.get_parameter("deadline_s").value), period_s),
            latency_capacity=int(self.get_parameter("latency_capacity").value),  # report
            streak_limit=int(self.get_parameter("report_streak_limit").value),  # report
        )
        self.wait_s = float(self.get_parameter("lockstep_command_wait_s").value)
        self.arm_after_periods = int(self.get_parameter("arm_after_periods").value)
        self._t_offset_ns = 0
        self.arm_timeout_s = float(self.get_parameter("arm_timeout_s").value)

        # Shared between the subscription callback and the loop thread.
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._plant_lock = threading.Lock()
        self._cmd_tau = np.zeros(len(self.names))
        self._cmd_state_ns = -1  # state stamp the newest valid command answers
        self._cmd_arrival = -math.inf  # time.monotonic() of its arrival
        self._published_at: dict[int, float] = {}
        self._stop = threading.Event()
        self.start_gated = bool(self.get_parameter("start_gated").value)
        self._gate_open = not self.start_gated  # guarded by _cond
        self.rejected = 0
        self.last_reject = ""
        self.missing = 0
        self.zero_torque_periods = 0
        self.events = 0
        self.last_event = ""
        self.latch = FaultLatch()
        self._t0_wall_ns = time.time_ns()

        loop_qos = ros_util.loop_pub_qos(self.lockstep)
        self.state_pub = ros_util.CountingPublisher(
            self, JointState, interfaces.JOINT_STATES, loop_qos, self._stop.is_set
        )
        self.clock_pub = (
            ros_util.CountingPublisher(self, Clock, interfaces.CLOCK, loop_qos, self._stop.is_set)
            if self.lockstep
            else None
        )
        self.diag_pub = ros_util.CountingPublisher(
            self, ros_util.DiagnosticArray, interfaces.DIAGNOSTICS, ros_util.EVENTS_PUB_QOS
        )
        self.create_subscription(
            JointTorqueCommand, interfaces.JOINT_TORQUE_COMMAND, self._on_command, ros_util.LOOP_QOS
        )
        self.create_service(Trigger, interfaces.DRIVER_RESET, self._on_reset)
        self.create_service(Trigger, interfaces.DRIVER_CLEAR_FAULT, self._on_clear_fault)
        self.create_service(SetBool, interfaces.DRIVER_GATE, self._on_gate)
        ros_util.serve_topic_status(
            self, [p for p in (self.state_pub, self.clock_pub, self.diag_pub) if p is not None]
        )
        self.create_timer(float(self.get_parameter("diagnostics_period_s").value), self._diagnose)
        self._state_msg = JointState(name=self.names)
        self._init_timing_report()
        self.create_service(Trigger, interfaces.DRIVER_TIMING_REPORT, self._on_timing_report)
        self._thread = threading.Thread(target=self._run_loop, name="sim-loop", daemon=True)
        self._thread.start()
        self.placement: dict[str, object] = self._apply_thread_placement()
        self.get_logger().info(
            f"{spec.name}: {mode}, period {period_s * 1e3:.3f} ms, "
            f"{self.config.substeps} substeps, torque limits "
            f"{[round(lim.torque_max_nm, 1) for lim in limits]} N·m"
        )

    # -- time ---------------------------------------------------------------------------

    def _now_ns(self) -> int:
        """Stamp of the current state: simulated time, or wall time in real time."""
        if self.lockstep:
            return self._t_offset_ns + self.leg.step_count * self.period_ns
        return time.time_ns()

    # -- subscription: validate and store ------------------------------------------------

    def _on_command(self, msg: JointTorqueCommand) -> None:
        arrival = time.monotonic()
        try:
            tau = validate_command(msg.name, msg.effort, self.order)
        except CommandRejected as exc:
            self.rejected += 1
            self.last_reject = exc.reason
            self.get_logger().warning(
                f"rejected torque command: {exc.reason}", throttle_duration_sec=1.0
            )
            return
        state_ns = ros_util.stamp_ns(msg.state_stamp)
        with self._cond:
            self._cmd_tau = tau
            self._cmd_state_ns = state_ns
            self._cmd_arrival = arrival
            self._cond.notify_all()
            published = self._published_at.get(state_ns)
        if published is not None and state_ns != self._report_last_answered_ns:
            # Timing report only: the latency of every first answer, also those that came
            # after the period (the monitor sees a command only until the next period).
            self._report_last_answered_ns = state_ns
            self._report_arrivals.add(max(arrival - published, 0.0))

    # -- loops --------------------------------------------------------------------------

    def _publish_state(self, stamp_ns: int, tau_applied: Any) -> None:
        msg = self._state_msg
        msg.header.stamp = ros_util.to_stamp(stamp_ns)
        msg.position = self.leg.q_rad.tolist()
        msg.velocity = self.leg.qd_rad_s.tolist()
        msg.effort = list(map(float, tau_applied))
        t_pub = time.monotonic()
        if not self.lockstep:  # timing report only: the achieved period
            if self._report_last_pub > 0.0:
                self._report_intervals.add(t_pub - self._report_last_pub)
            self._report_last_pub = t_pub
        with self._lock:
            self._published_at[stamp_ns] = t_pub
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
            self._fault(FaultCode.INTEGRATION, f"integration failed: {exc}")
            return np.zeros(len(self.names))
        if result.has_events():
            self.events += 1
            self.last_event = result.describe_events(self.names)
        return result.tau_applied_nm

    def _fault(self, code: FaultCode, reason: str) -> None:
        """Latch a fault (the first one stands until clear_fault) and log it once."""
        if self.latch.trip(code, reason, time.monotonic()):
            self._report_faults.append(
                {
                    "after_s": round(time.monotonic() - self._report_t0, 3),
                    "period": self.monitor.counters().periods,
                    "code": code.value,
                    "reason": reason,
                }
            )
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
            self._fault(FaultCode.LOOP_DIED, f"simulation loop died: {exc!r}")
            raise

    def _lockstep_loop(self) -> None:
        tau_applied: Any = np.zeros(len(self.names))
        started = False  # simulated time stands still until the first command
        while not self._stop.is_set():
            if not self._wait_gate():
                return
            stamp = self._now_ns()
            self._publish_state(stamp, tau_applied)
            answered, tau = self._wait_command(stamp, started)
            if self._stop.is_set():
                return
            started = True
            if self.latch.active:
                # Latched fault (the plant refuses to step until a reset): offer the state
                # at the republish rate instead of spinning on it.
                self._stop.wait(LOCKSTEP_REPUBLISH_S)
                continue
            if not answered:
                self.zero_torque_periods += 1
                self.missing += 1
                self.get_logger().warning(
                    f"no command for the state at t={stamp / NS:.3f} s within "
                    f"{self.wait_s:.2f} s; integrating with zero torque",
                    throttle_duration_sec=1.0,
                )
                tau = np.zeros(len(self.names))
            tau_applied = self._step(tau)

    def _wait_gate(self) -> bool:
        """Block while the start gate is closed; False when the node is stopping."""
        with self._cond:
            while not self._gate_open and not self._stop.is_set():
                self._cond.wait(LOCKSTEP_REPUBLISH_S)
        return not self._stop.is_set()

    def _wait_command(self, stamp: int, started: bool) -> tuple[bool, Any]:
        """Wait for the command answering the state `stamp` (lockstep).

        Before the first command ever arrives the wait has no limit: behind the start
        gate (the graph was connected before it opened) each state is published once;
        without it (manual start) the state is offered again every LOCKSTEP_REPUBLISH_S
        until someone answers. Afterwards the wait ends after wait_s.
        """
        deadline = time.monotonic() + self.wait_s
        with self._cond:
            while self._cmd_state_ns != stamp and not self._stop.is_set():
                if started:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        break
                    self._cond.wait(remaining)
                elif not self._cond.wait(LOCKSTEP_REPUBLISH_S) and not self.start_gated:
                    self._cond.release()
                    try:
                        self._publish_state(stamp, np.zeros(len(self.names)))
                    finally:
                        self._cond.acquire()
            return self._cmd_state_ns == stamp, self._cmd_tau.copy()

    def _realtime_loop(self) -> None:
        period_s = self.period_ns / NS
        tau_applied: Any = np.zeros(len(self.names))
        if not self._wait_gate():
            return
        next_t = time.monotonic()
        self._rearm()
        stamp = self._now_ns()
        self._publish_state(stamp, tau_applied)
        while not self._stop.is_set():
            next_t += period_s
            _sleep_until(next_t)
            if not self._gate_open:
                # Gate closed (end of a recorded run): the simulated leg stands still, no
                # state is published; on reopening the loop starts afresh.
                if not self._wait_gate():
                    return
                next_t = time.monotonic()
                self._rearm()
                self.monitor.reset()
            now = time.monotonic()
            with self._lock:
                answered = self._cmd_state_ns == stamp
                latency = (
                    self._cmd_arrival - self._published_at.get(stamp, now) if answered else None
                )
                tau = self._cmd_tau.copy()
                age = now - self._cmd_arrival
            # Deadlines are watched once the loop has closed: `arm_after_periods` answered
            # periods in a row (start-up of the controller's first callbacks is slow).
            self._streak = self._streak + 1 if answered else 0
            if answered and self._first_answer is None:
                self._first_answer = now
            armed = self._armed
            if not armed and self._streak >= self.arm_after_periods:
                armed = self._armed = True
                self.get_logger().info(
                    f"loop closed; deadline watch armed after {self._streak} periods"
                )
            elif (
                not armed
                and self._first_answer is not None
                and now - self._first_answer > self.arm_timeout_s
            ):
                # Commands arrive but never on time for long: as unsafe as a missed streak.
                self._fault(
                    FaultCode.LOOP_NEVER_CLOSED,
                    f"control loop never met its deadline for {self.arm_after_periods} periods "
                    f"in a row within {self.arm_timeout_s:.1f} s of the first command",
                )
            status = self.monitor.record(latency) if armed else DeadlineStatus.OK
            if status is DeadlineStatus.FAULT:
                c = self.monitor.counters()
                self._fault(
                    FaultCode.DEADLINE_STREAK,
                    f"control loop missed {c.consecutive_misses} deadlines in a row "
                    f"({c.late} late, {c.missing} missing of {c.periods})",
                )
            if self.latch.active or age > self.config.command_timeout_s:
                tau = np.zeros(len(self.names))
                self.zero_torque_periods += 1
            tau_applied = self._step(tau)
            if now - next_t > 10 * period_s:  # far behind (machine stalled): resynchronise
                next_t = now
            stamp = self._now_ns()
            self._publish_state(stamp, tau_applied)

    # -- timing report and thread placement (measurement and options only) -------------

    def _read_timing_parameters(self) -> None:
        """Timing report and thread placement (measurement and options only)."""
        p = self.get_parameter
        path = str(p("timing_report_path").value)
        self.report_path: Path | None = Path(path) if path else None
        try:
            cpus = parse_cpu_list(str(p("cpu_affinity").value))
            loop_cpus = parse_cpu_list(str(p("loop_cpu_affinity").value)) or cpus
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self._placement_request = (
            cpus,
            int(p("rt_priority").value),
            loop_cpus,
            int(p("loop_rt_priority").value),
        )

    def _init_timing_report(self) -> None:
        capacity = int(self.get_parameter("latency_capacity").value)
        self._report_arrivals = LatencyStats(capacity)
        self._report_intervals = LatencyStats(capacity)
        self._report_faults: list[dict[str, object]] = []
        self._report_last_answered_ns = -1
        self._report_last_pub = 0.0
        self._report_started = time.monotonic()
        self._reset_timing_report()

    def _reset_timing_report(self) -> None:
        """Start the report's window (at start and with the monitor on clear_fault)."""
        self._report_t0 = time.monotonic()
        self._report_steps0 = self.leg.step_count
        self._report_zero0 = self.zero_torque_periods
        self._report_arrivals.clear()
        self._report_intervals.clear()
        self._report_faults.clear()

    def _report_rate_hz(self) -> float:
        elapsed = time.monotonic() - self._report_t0
        return (self.leg.step_count - self._report_steps0) / elapsed if elapsed > 0 else 0.0

    def timing_summary(self) -> dict[str, object]:
        """The deadline monitor's figures since the window start, as plain JSON types."""
        c = self.monitor.counters()
        fault = self.latch.fault
        period_s = self.period_ns / NS
        window_s = time.monotonic() - self._report_t0
        in_period = self.monitor.latency
        samples = in_period.samples_s()
        within_safe = int(np.count_nonzero(samples < SAFE_LATENCY_S))
        periods = c.periods
        steps = self.leg.step_count - self._report_steps0
        return {
            "node": self.get_fully_qualified_name(),
            "pid": os.getpid(),
            "mode": "lockstep" if self.lockstep else "realtime",
            "executor": os.environ.get(ros_util.EXECUTOR_ENV, "single") or "single",
            "placement": self.placement,
            "period_s": period_s,
            "deadline_s": self.monitor.deadline_s,
            "safe_latency_s": SAFE_LATENCY_S,
            "window_s": window_s,
            "uptime_s": time.monotonic() - self._report_started,
            "steps": steps,
            "loop_rate_hz": self._report_rate_hz(),
            "periods": periods,
            "on_time": c.on_time,
            "late": c.late,
            "missing": c.missing,
            "on_time_share": c.on_time / periods if periods else None,
            "within_safe_latency_share": within_safe / periods if periods else None,
            "longest_miss_streak": c.longest_streak,
            "consecutive_misses": c.consecutive_misses,
            # How often a fault-long streak (> report_streak_limit, by default
            # max_consecutive_misses) began: the faults the loop would have latched had
            # each been cleared at once.
            "miss_streaks": self.monitor.streaks(),
            "first_fault_long_after_s": (
                None
                if self.monitor.first_fault_streak_at is None
                else self.monitor.first_fault_streak_at - self._report_t0
            ),
            "max_consecutive_misses": int(self.get_parameter("max_consecutive_misses").value),
            "monitor_armed": periods > 0,
            "window_miss_ratio": c.window_miss_ratio,
            "status": self.monitor.status.value,
            "fault_code": fault.code.value if fault else "",
            "fault_reason": fault.reason if fault else "",
            "faults": list(self._report_faults),
            "zero_torque_periods": self.zero_torque_periods - self._report_zero0,
            "rejected_commands": self.rejected,
            "latency_capacity": in_period.capacity,
            "latency_truncated": c.on_time + c.late > in_period.count,
            # Commands answered before the next period (what the monitor counts).
            "latency_in_period": _summary_dict(in_period.summary()),
            # First answer to each state however late (the tail the monitor cannot see).
            "latency_all_answers": _summary_dict(self._report_arrivals.summary()),
            "answers": self._report_arrivals.count,
            # Independent of the monitor's arming: first answers within the deadline (and
            # within SAFE_LATENCY_S) per state published in the window.
            "answered_within_deadline_share": _share_below(
                self._report_arrivals, self.monitor.deadline_s, steps
            ),
            "answered_within_safe_share": _share_below(
                self._report_arrivals, SAFE_LATENCY_S, steps
            ),
            "publish_interval": _summary_dict(self._report_intervals.summary()),
            "overruns_1_5_period": int(
                np.count_nonzero(self._report_intervals.samples_s() > 1.5 * period_s)
            ),
        }

    def _write_timing_report(self, reason: str) -> dict[str, object]:
        summary = self.timing_summary()
        summary["written_on"] = reason
        if self.report_path is not None:
            self.report_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.report_path.with_suffix(self.report_path.suffix + ".tmp")
            tmp.write_text(json.dumps(summary, indent=2) + "\n")
            tmp.replace(self.report_path)
        return summary

    def _on_timing_report(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        try:
            summary = self._write_timing_report("request")
        except OSError as exc:
            res.success, res.message = False, f"cannot write {self.report_path}: {exc}"
            return res
        res.success, res.message = True, json.dumps(summary)
        return res

    def _apply_thread_placement(self) -> dict[str, object]:
        """Apply the CPU-affinity and SCHED_FIFO parameters; log what could not be."""
        cpus, prio, loop_cpus, loop_prio = self._placement_request
        loop_tid = self._thread.native_id
        placement: dict[str, object] = {
            "cpu_affinity": sorted(cpus),
            "rt_priority": prio,
            "loop_cpu_affinity": sorted(loop_cpus),
            "loop_rt_priority": loop_prio,
            "errors": [],
        }
        errors: list[str] = placement["errors"]  # type: ignore[assignment]
        for tid in _thread_ids():
            is_loop = tid == loop_tid
            errors += set_thread_placement(
                tid, loop_cpus if is_loop else cpus, loop_prio if is_loop else prio
            )
        if errors:  # one line: the same refusal usually hits every thread
            kinds: dict[str, int] = {}
            for error in errors:
                what = error.split(": ", 1)[-1]
                kinds[what] = kinds.get(what, 0) + 1
            self.get_logger().warning(
                "thread placement not applied: "
                + "; ".join(
                    f"{what} ({n} thread{'s' if n > 1 else ''})" for what, n in kinds.items()
                )
            )
        if cpus or loop_cpus or prio or loop_prio:
            self.get_logger().info(
                f"thread placement: process CPUs {sorted(cpus) or 'inherited'}, SCHED_FIFO "
                f"{prio or 'off'}; loop thread CPUs {sorted(loop_cpus) or 'inherited'}, "
                f"SCHED_FIFO {loop_prio or 'off'}" + (" (with errors)" if errors else "")
            )
        return placement

    # -- services and diagnostics ---------------------------------------------------------

    def _on_reset(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self._plant_lock:
            # Simulated time goes on across a reset: nodes refuse time running backwards.
            self._t_offset_ns += self.leg.step_count * self.period_ns
            self.leg.reset(self.q0, np.zeros(len(self.names)))
        res.success, res.message = True, "plant reset to the initial posture"
        return res

    def _rearm(self) -> None:
        """Start watching deadlines afresh: armed after the next answered streak."""
        self._armed = False
        self._streak = 0  # periods answered in a row before the watch is armed
        self._first_answer: float | None = None

    def _on_gate(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        """Open (data=true) or close the start gate: time runs only while it is open.

        Closing lets the period under way finish (its state answered and integrated);
        then nothing more is published until it opens again.
        """
        with self._cond:
            was = self._gate_open
            self._gate_open = bool(req.data)
            self._cond.notify_all()
        res.success = True
        state = "open" if req.data else "closed"
        res.message = f"gate {state}" + ("" if was != bool(req.data) else " (already)")
        self.get_logger().info(f"start gate {state}")
        return res

    def _on_clear_fault(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self._rearm()
        self.monitor.reset()
        self._reset_timing_report()  # the report's window starts with the monitor's
        fault = self.latch.clear()
        res.success = True
        res.message = f"cleared: {fault.code.value}: {fault.reason}" if fault else "no fault"
        return res

    def _diagnose(self) -> None:
        c = self.monitor.counters()
        # The last DIAG_LATENCY_SAMPLES only: sorting the whole buffer (up to 1e5 samples)
        # once a second held the GIL for ~2 ms (docs/LOOP_TIMING.md).
        lat = self.monitor.latency.summary(last=DIAG_LATENCY_SAMPLES)
        level = ros_util.OK
        message = "running"
        fault = self.latch.fault
        if fault is not None:
            level, message = ros_util.ERROR, fault.reason
        elif self.missing or self.rejected or c.window_miss_ratio > 0:
            level, message = ros_util.WARN, "commands missing, late or rejected"
        elif not self.lockstep and c.periods == 0 and self._report_arrivals.count > 0:
            # Reporting only: the monitor arms once the loop has closed, so a loop that
            # never answers in time is not watched at all (docs/LOOP_TIMING.md).
            level, message = (
                ros_util.WARN,
                (
                    f"deadline monitor not armed: {self._report_arrivals.count} commands "
                    "arrived, none within its period"
                ),
            )
        values: dict[str, object] = {
            interfaces.DIAG_ROLE: interfaces.ROLE_JOINT_DRIVER,
            interfaces.DIAG_FAULT_CODE: fault.code.value if fault else "",
            "mode": "lockstep" if self.lockstep else "realtime",
            "gate": "open" if self._gate_open else "closed",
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
            values.update(
                latency_p50_ms=f"{lat.p50_s * 1e3:.3f}",
                latency_p99_ms=f"{lat.p99_s * 1e3:.3f}",
                latency_max_ms=f"{lat.max_s * 1e3:.3f}",
            )
        if not self.lockstep:
            values.update(
                latency_p999_ms=f"{lat.p999_s * 1e3:.3f}" if lat else "",
                periods=c.periods,
                on_time_share=f"{c.on_time / c.periods:.5f}" if c.periods else "",
                longest_miss_streak=c.longest_streak,
                loop_rate_hz=f"{self._report_rate_hz():.1f}",
            )
        stamp = ros_util.to_stamp(self._now_ns())
        self.diag_pub.publish(
            ros_util.diagnostic(self, "exo_sim: sim_joint_driver", level, message, values, stamp)
        )

    def close(self) -> None:
        """Stop the loop thread."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=2.0)
        if self.report_path is not None:
            try:
                self._write_timing_report("shutdown")
            except OSError as exc:
                self.get_logger().error(f"cannot write the timing report: {exc}")


class _StreakCountingMonitor(DeadlineMonitor):
    """A DeadlineMonitor that also counts miss streaks by length (timing report only).

    The rules and the status are DeadlineMonitor's; the counts tell how often a streak
    longer than `streak_limit` began (by default the monitor's own max_consecutive_misses:
    how often the loop would have faulted had each fault been cleared at once), and when
    the first one began.
    """

    #: Upper bounds of the streak-length bins: 1, 2-5, 6-20, 21-100, longer.
    BINS = (1, 5, 20, 100)

    def __init__(self, *args: Any, streak_limit: int = 0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        own = int(args[1] if len(args) > 1 else kwargs["max_consecutive_misses"])
        self.streak_limit = streak_limit or own
        self._reset_streaks()

    def _reset_streaks(self) -> None:
        self.streak_bins = [0] * (len(self.BINS) + 1)
        self.fault_streaks = 0
        self.first_fault_streak_at: float | None = None  # time.monotonic()
        self._run = 0

    def record(self, latency_s: float | None) -> DeadlineStatus:
        status = super().record(latency_s)
        run = self._streak  # the base class's current streak (no allocation per period)
        if run == self.streak_limit + 1:
            self.fault_streaks += 1
            if self.first_fault_streak_at is None:
                self.first_fault_streak_at = time.monotonic()
        if run == 0 and self._run > 0:
            index = next((i for i, b in enumerate(self.BINS) if self._run <= b), len(self.BINS))
            self.streak_bins[index] += 1
        self._run = run
        return status

    def streaks(self) -> dict[str, int]:
        """Finished (and the ongoing) miss streaks by length, and how many were too long."""
        bins = list(self.streak_bins)
        if self._run > 0:
            index = next((i for i, b in enumerate(self.BINS) if self._run <= b), len(self.BINS))
            bins[index] += 1
        labels = ("1", "2-5", "6-20", "21-100", ">100")
        return {
            "fault_long": self.fault_streaks,
            "limit": self.streak_limit,
            **{f"len_{k}": v for k, v in zip(labels, bins, strict=True)},
        }

    def reset(self) -> None:
        super().reset()
        self._reset_streaks()


def _summary_dict(summary: LatencySummary | None) -> dict[str, float | int] | None:
    """A LatencySummary in ms for the JSON report."""
    if summary is None:
        return None
    return {
        "n": summary.n_samples,
        "p50_ms": summary.p50_s * 1e3,
        "p99_ms": summary.p99_s * 1e3,
        "p999_ms": summary.p999_s * 1e3,
        "max_ms": summary.max_s * 1e3,
    }


def _share_below(stats: LatencyStats, bound_s: float, total: int) -> float | None:
    """Share of `total` that the samples below `bound_s` make (None if total is 0)."""
    if total <= 0:
        return None
    return int(np.count_nonzero(stats.samples_s() < bound_s)) / total


def parse_cpu_list(text: str) -> set[int]:
    """A taskset-style CPU list ('0', '0-1', '0,2-3'); empty for ''.

    Raises:
        ValueError: On a malformed list.
    """
    cpus: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(f"bad CPU list {text!r} (expected e.g. '0', '0-1', '0,2')") from None
        if first < 0 or last < first:
            raise ValueError(f"bad CPU range {part!r} in {text!r}")
        cpus.update(range(first, last + 1))
    return cpus


def _thread_ids() -> list[int]:
    """Kernel thread ids of this process (Linux /proc; just this thread elsewhere)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [threading.get_native_id()]


def set_thread_placement(tid: int, cpus: set[int], rt_priority: int) -> list[str]:
    """Pin one thread to `cpus` (if any) and make it SCHED_FIFO `rt_priority` (if > 0).

    Returns:
        What could not be applied (not permitted, CPU absent, no such thread), one line each.
    """
    errors = []
    if cpus:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError as exc:
            errors.append(f"thread {tid}: affinity {sorted(cpus)}: {exc.strerror}")
    if rt_priority > 0:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(rt_priority))
        except OSError as exc:
            errors.append(f"thread {tid}: SCHED_FIFO {rt_priority}: {exc.strerror}")
    return errors


def _sleep_until(t_monotonic: float) -> None:
    """Sleep to within ~0.1 ms of the target, then spin the rest (sleep is coarse)."""
    remaining = t_monotonic - time.monotonic()
    if remaining > 2e-4:
        time.sleep(remaining - 1.5e-4)
    while time.monotonic() < t_monotonic:
        pass


def main(args: list[str] | None = None) -> int:
    """Entry point of `ros2 run exo_sim sim_joint_driver`."""
    return ros_util.run_node(SimJointDriver, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
