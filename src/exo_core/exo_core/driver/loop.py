"""The joint driver's period loop, shared by the simulated and the real drivers (ROS-free).

One `DriverLoop` runs in the driver's control thread. Each period it publishes the joints'
state, takes the newest valid torque command and applies it to the joints for one period.
The node around it validates commands (`submit`), publishes what the loop hands it, and
serves the gate and the fault reset; the joints behind it are a simulated plant or the
drives (`Joints`). Clock and sleep are injected, so the rules are unit-tested without
ROS and without waiting.

Modes:

- lockstep (simulated time): a period is applied only once the command computed from its
  state (matched by the state stamp) has come. Once a command has come, a state left
  unanswered for `lockstep_command_wait_s` of wall time latches COMMAND_MISSING (a dead
  controller; the plant then stands still). Before the first command the wait has no
  limit, so a graph started slowly loses nothing.
- real time: a period every `period_ns` of the clock, the law evaluated on the newest
  state with the newest setpoint. What is watched is the setpoint's age at use (now minus
  the publication of the state it was computed from): at least one period, since the
  answer to a state is used from the next period on. The watch arms once setpoints have
  been fresh (not expired) for `arm_after_periods` periods in a row; then a setpoint older
  than `command_timeout_s` latches SETPOINT_EXPIRED, and more than
  `max_consecutive_misses` periods in a row with a setpoint older than `deadline_s`
  latch DEADLINE_STREAK. Setpoints that arrive but never stay fresh that long within
  `arm_timeout_s` of the first latch LOOP_NEVER_CLOSED. The loop's own schedule (how late
  each period starts, periods skipped after a stall) goes to the timing report.

The command is a joint-level setpoint (exo_core.control.joint_impedance): each period the
loop evaluates its law on the joints' state of that period, clipped to the joints' torque
limit. In lockstep that is the state the command was computed from, so the torque is the
controller's own prediction; in real time it is the newest state, with the setpoint's
age rule (`setpoint_hold_s`, then the stiffness ramps out until `command_timeout_s`).

Joint guard (exo_core.safety.guard, optional): every applied period the measured state is
checked (non-finite, beyond the range of motion plus a margin, above the speed limit,
sustained oscillation), a trip latches its fault, and the torque to apply is rate-limited;
a latched fault applies zero torque at once (never ramped) and the rate limiter starts
again from zero, so after a clear the torque ramps in.

Invariants: a latched fault (exo_core.safety.latch) makes every period apply zero torque
until `clear_fault`; a command older than `command_timeout_s` is never applied (zero
torque); the start gate, while closed, stops time (nothing is applied or published).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np
import numpy.typing as npt

from exo_core import interfaces, rt
from exo_core.control.joint_impedance import AgeRule, JointSetpoint, evaluate
from exo_core.driver.report import ReportCounters, TimingReport
from exo_core.errors import ConfigError, ExoError
from exo_core.interfaces import NS_PER_S, DiagnosticLevel
from exo_core.safety.guard import JointGuard
from exo_core.safety.latch import Fault, FaultCode, FaultLatch
from exo_core.safety.timing import DeadlineStatus, StreakCountingMonitor

FloatArray = npt.NDArray[np.float64]

#: Latency samples the once-a-second diagnostic summarises (2 s at 1 kHz): sorting the
#: whole buffer (up to 1e5 samples) once a second held the GIL for ~2 ms.
DIAG_LATENCY_SAMPLES = 2000
#: Periods over which the monitor's miss ratio is taken.
MISS_WINDOW = 1000
#: States kept for matching an arriving command to its publication time (4 s at 1 kHz); a
#: command for a state not among them (older, or never published here) is refused.
PUBLISHED_KEPT = 4096


class JointsFault(ExoError):  # noqa: N818 (a fault the loop latches, not a caller's error)
    """The joints could not apply a period (a non-finite simulated state, a drive fault).

    The loop latches `code` and applies zero torque from then on.
    """

    def __init__(self, code: FaultCode, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


class Joints(Protocol):
    """What the loop drives: a simulated plant or the drives."""

    def stamp_ns(self) -> int:
        """Stamp of the current state (simulated time in lockstep, wall time otherwise)."""
        ...

    def state(self) -> tuple[FloatArray, FloatArray]:
        """The current measured positions (rad) and velocities (rad/s), model order."""
        ...

    def apply(self, tau_nm: FloatArray) -> FloatArray:
        """Apply `tau_nm` for one period; return the torque actually applied (N·m).

        Raises:
            JointsFault: When the period could not be applied.
        """
        ...


class Log(Protocol):
    """The node's logger (rclpy's RcutilsLogger fits)."""

    def info(self, message: str) -> bool | None:
        """Log at INFO."""
        ...

    def warning(self, message: str) -> bool | None:
        """Log at WARN."""
        ...

    def error(self, message: str) -> bool | None:
        """Log at ERROR."""
        ...


#: publish(stamp_ns, tau_applied): hand a state to the node for publication.
Publish = Callable[[int, FloatArray], None]


@dataclass(frozen=True)
class LoopConfig:
    """The loop's rules (the node builds it from its parameters)."""

    n_joints: int
    period_ns: int
    lockstep: bool
    command_timeout_s: float
    lockstep_command_wait_s: float
    start_gated: bool
    deadline_s: float
    max_consecutive_misses: int
    max_miss_ratio: float
    arm_after_periods: int
    arm_timeout_s: float
    latency_capacity: int
    effort_limit_nm: tuple[float, ...]
    """The joints' torque limit (N·m, positive, one per joint): every command is clipped
    to the smaller of it and the command's own limit."""
    setpoint_hold_s: float = 0.0
    """Real time: a setpoint younger than this is used as is; older, its stiffness ramps
    out until command_timeout_s (must be smaller)."""
    setpoint_advance: bool = False
    """Real time: move the position setpoint along its velocity by its age."""
    report_streak_limit: int = 0
    republish_s: float = 0.1
    """Wall time between offers of a state nobody answered yet, and the poll of a closed
    gate or a latched lockstep loop (s)."""

    def __post_init__(self) -> None:
        limits = self.effort_limit_nm
        if (
            not isinstance(limits, tuple)
            or len(limits) != self.n_joints
            or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and v < math.inf
                for v in limits
            )
        ):
            raise ConfigError(
                f"effort_limit_nm must be {self.n_joints} positive finite numbers, got {limits!r}"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "effort_limit_nm":
                continue
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise ConfigError(f"{f.name} must be a bool, got {value!r}")
            elif f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ConfigError(f"{f.name} must be a non-negative integer, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{f.name} must be a number, got {value!r}")
            elif not math.isfinite(value) or value < 0:
                raise ConfigError(f"{f.name} must be finite and non-negative, got {value!r}")
        for name in ("n_joints", "period_ns", "latency_capacity", "arm_after_periods"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("command_timeout_s", "lockstep_command_wait_s", "deadline_s", "republish_s"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if self.max_miss_ratio > 1:
            raise ConfigError(f"max_miss_ratio must be in [0, 1], got {self.max_miss_ratio}")
        self.age_rule()  # hold_s < command_timeout_s

    def age_rule(self) -> AgeRule:
        """The setpoint age rule of real time.

        Raises:
            ConfigError: setpoint_hold_s is not below command_timeout_s.
        """
        return AgeRule(self.setpoint_hold_s, self.command_timeout_s, self.setpoint_advance)

    @property
    def period_s(self) -> float:
        """Control period (s)."""
        return self.period_ns / NS_PER_S


@dataclass(frozen=True)
class Health:
    """The loop's diagnostic level and message."""

    level: DiagnosticLevel
    message: str


class DriverLoop:
    """The period loop of a joint driver; `run` is the control thread's target."""

    def __init__(
        self,
        config: LoopConfig,
        joints: Joints,
        publish: Publish,
        log: Log,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep_until: Callable[[float], None] = rt.sleep_until,
        guard: JointGuard | None = None,
    ) -> None:
        """A loop that has not started.

        `clock` is monotonic seconds; `sleep_until` sleeps to a time of that clock (real
        time); both are injected so tests need not wait. `guard`: the joint guard (used
        by the control thread only), or None for none.
        """
        self.config = config
        self._joints = joints
        self._publish_sink = publish
        self._log = log
        self._clock = clock
        self._sleep_until = sleep_until
        self.latch = FaultLatch()
        #: Called once with each fault that latches, from the thread that latched it (the
        #: node publishes its diagnostic at once); it must not block.
        self.on_fault: Callable[[Fault], None] | None = None
        self.monitor = StreakCountingMonitor(
            config.period_s,
            config.max_consecutive_misses,
            config.max_miss_ratio,
            window=MISS_WINDOW,
            deadline_s=config.deadline_s,
            latency_capacity=config.latency_capacity,
            streak_limit=config.report_streak_limit,
            clock=clock,
        )
        self.report = TimingReport(config.latency_capacity, clock)
        self._limit_nm = np.array(config.effort_limit_nm, dtype=np.float64)
        self._limit_nm.setflags(write=False)
        self._rule = config.age_rule()
        if guard is not None and guard.config.n_joints != config.n_joints:
            raise ConfigError(
                f"the guard has {guard.config.n_joints} joints, the loop {config.n_joints}"
            )
        self._guard = guard
        self.joints_lock = threading.Lock()
        """Held while the joints apply a period; hold it to reset them from another thread."""
        # Shared between the node's callbacks and the loop thread (under _cond).
        self._cond = threading.Condition(threading.Lock())
        self._cmd = JointSetpoint.zero(config.n_joints)
        self._cmd_state_ns = -1  # state stamp the newest valid command answers
        self._cmd_made_at = -math.inf  # clock() of the publication of the state it answers
        self._published_at: OrderedDict[int, float] = OrderedDict()
        self._gate_open = not config.start_gated
        self._stop = threading.Event()
        # Counters since start (the report's window subtracts its start values).
        self.steps = 0
        self.missing = 0
        self.zero_torque_periods = 0
        self.rejected = 0
        self.last_reject = ""
        self._last_warning = -math.inf
        self._rearm()

    # -- the node's side ------------------------------------------------------------------

    def submit(self, setpoint: JointSetpoint, state_ns: int) -> bool:
        """A validated command computed from the state stamped `state_ns` (any thread).

        Returns False, and counts a rejection, for a command that answers a state this
        loop did not publish (or no longer remembers) or one older than the command in
        force: a second publisher or a late duplicate never displaces a newer setpoint.
        """
        arrival = self._clock()
        with self._cond:
            published = self._published_at.get(state_ns)
            if published is None or state_ns < self._cmd_state_ns:
                reason = (
                    f"command for a state this driver did not publish (stamp {state_ns} ns)"
                    if published is None
                    else f"command for state {state_ns} ns older than the one in force"
                )
            else:
                reason = ""
                self._cmd = setpoint
                self._cmd_state_ns = state_ns
                self._cmd_made_at = published
                self._cond.notify_all()
        if reason or published is None:
            self.reject(reason)
            return False
        # Timing report only: the latency of every first answer, also those that came
        # after the period (the setpoint in use is judged by its age).
        self.report.answered(state_ns, arrival - published)
        return True

    def reject(self, reason: str) -> None:
        """Count a command the node refused."""
        self.rejected += 1
        self.last_reject = reason

    def set_gate(self, is_open: bool) -> bool:
        """Open or close the start gate; return whether it was open.

        Closing lets the period under way finish; then time stands still until it opens.
        """
        with self._cond:
            was = self._gate_open
            self._gate_open = is_open
            self._cond.notify_all()
        return was

    @property
    def gate_open(self) -> bool:
        """Whether the start gate is open."""
        with self._cond:
            return self._gate_open

    def fault(self, code: FaultCode, reason: str) -> None:
        """Latch a fault (the first one stands until clear_fault); log it once."""
        if self.latch.trip(code, reason, self._clock()):
            fault = self.latch.fault
            if fault is not None:
                self.report.fault(fault, self.monitor.counters().periods)
            self._log.error(f"safety fault: {code.value}: {reason}; holding zero torque")
            if fault is not None and self.on_fault is not None:
                try:
                    self.on_fault(fault)
                except Exception as exc:  # reporting must never undo the safe state
                    self._log.error(f"on_fault callback failed: {exc!r}")

    def clear_refusal(self) -> str:
        """Why clear_fault must be refused now: a guard rule the joints still break.

        Reads the joints' state (any thread; the guard's state rules change nothing).
        """
        if self._guard is None:
            return ""
        with self.joints_lock:
            q, qd = self._joints.state()
        trip = self._guard.state_problem(q, qd)
        return "" if trip is None else f"the cause persists: {trip.reason}"

    def clear_fault(self) -> Fault | None:
        """Clear the latched fault; return it (None if there was none).

        The watch re-arms after the next streak of fresh setpoints, and must do so within
        arm_timeout_s of the clear (else LOOP_NEVER_CLOSED latches: a clear never turns a
        dead loop into a healthy-looking one); the report starts a new window.
        """
        self._rearm(arm_by=self._clock())
        self.monitor.reset()
        self.report.reset(self.counters())
        return self.latch.clear()

    def restart(self) -> None:
        """Let `run` be called again after stop() (the thread that ran must have ended).

        Counters, the report and a latched fault carry over: stopping is not a reset.
        """
        self._stop.clear()

    def stop(self) -> None:
        """Ask the loop to end (it returns within a period or a wait)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    @property
    def stopping(self) -> bool:
        """Whether stop() was called."""
        return self._stop.is_set()

    def counters(self) -> ReportCounters:
        """The loop's counters since start."""
        return ReportCounters(self.steps, self.zero_torque_periods, self.rejected)

    def timing_summary(self) -> dict[str, object]:
        """The report window's figures (plain JSON types)."""
        return self.report.summary(
            self.monitor,
            self.latch.fault,
            self.counters(),
            lockstep=self.config.lockstep,
            max_consecutive_misses=self.config.max_consecutive_misses,
        )

    def health(self) -> Health:
        """Diagnostic level and message.

        ERROR while a fault is latched; WARN on missing, late or rejected commands, or a
        real-time loop whose commands never close it; OK otherwise.
        """
        fault = self.latch.fault
        if fault is not None:
            return Health(DiagnosticLevel.ERROR, fault.reason)
        c = self.monitor.counters()
        if self.missing or self.rejected or c.window_miss_ratio > 0:
            return Health(DiagnosticLevel.WARN, "commands missing, late or rejected")
        if not self.config.lockstep and not self._fresh:
            return Health(DiagnosticLevel.WARN, "no fresh setpoint: zero torque")
        if not self.config.lockstep and not self._armed:
            return Health(DiagnosticLevel.WARN, "setpoint-age watch not armed yet")
        return Health(DiagnosticLevel.OK, "running")

    def diagnostic_values(self) -> dict[str, object]:
        """The loop's figures for /diagnostics (strings and numbers)."""
        c = self.monitor.counters()
        lat = self.monitor.latency.summary(last=DIAG_LATENCY_SAMPLES)
        values: dict[str, object] = {
            "mode": "lockstep" if self.config.lockstep else "realtime",
            interfaces.DIAG_GATE: "open" if self.gate_open else "closed",
            "steps": self.steps,
            "rejected_commands": self.rejected,
            "last_rejection": self.last_reject,
            "missing_commands": self.missing + c.missing,
            "late_commands": c.late,
            "zero_torque_periods": self.zero_torque_periods,
        }
        if lat is not None:
            values.update(
                latency_p50_ms=f"{lat.p50_s * 1e3:.3f}",
                latency_p99_ms=f"{lat.p99_s * 1e3:.3f}",
                latency_max_ms=f"{lat.max_s * 1e3:.3f}",
            )
        if not self.config.lockstep:
            values.update(
                latency_p999_ms=f"{lat.p999_s * 1e3:.3f}" if lat else "",
                periods=c.periods,
                on_time_share=f"{c.on_time / c.periods:.5f}" if c.periods else "",
                longest_miss_streak=c.longest_streak,
                loop_rate_hz=f"{self.report.rate_hz(self.counters()):.1f}",
            )
        return values

    # -- the control thread ---------------------------------------------------------------

    def run(self) -> None:
        """Run until stop(); a loop that raises latches LOOP_DIED and re-raises."""
        try:
            if self.config.lockstep:
                self._lockstep_loop()
            else:
                self._realtime_loop()
        except Exception as exc:
            if self._stop.is_set():
                return  # shutting down: the node's context went away under the loop
            self.fault(FaultCode.LOOP_DIED, f"driver loop died: {exc!r}")
            raise

    def _zeros(self) -> FloatArray:
        return np.zeros(self.config.n_joints)

    def _publish(self, stamp_ns: int, tau_applied: FloatArray) -> None:
        t_pub = self._clock()
        if not self.config.lockstep:  # timing report only: the achieved period
            self.report.published(t_pub)
        with self._cond:
            self._published_at[stamp_ns] = t_pub
            self._published_at.move_to_end(stamp_ns)
            while len(self._published_at) > PUBLISHED_KEPT:
                self._published_at.popitem(last=False)
        self._publish_sink(stamp_ns, tau_applied)

    def _apply(self, tau: FloatArray) -> FloatArray:
        guard = self._guard
        if guard is not None:
            q, qd = self._joints.state()
            trip = guard.check(q, qd)
            if trip is not None:
                self.fault(FaultCode(trip.kind), trip.reason)
            if self.latch.active:
                guard.reset()  # zero at once; after a clear the torque ramps in from zero
                tau = self._zeros()
            else:
                tau = guard.limit(tau, self.config.period_s)
        try:
            with self.joints_lock:
                applied = self._joints.apply(tau)
        except JointsFault as exc:
            self.fault(exc.code, exc.reason)
            return self._zeros()
        self.steps += 1
        return applied

    def _warn(self, message: str) -> None:
        """A warning at most once a second (the loop may repeat it every period)."""
        now = self._clock()
        if now - self._last_warning >= 1.0:
            self._last_warning = now
            self._log.warning(message)

    def _wait_gate(self) -> bool:
        """Block while the start gate is closed; False when the loop is stopping."""
        with self._cond:
            while not self._gate_open and not self._stop.is_set():
                self._cond.wait(self.config.republish_s)
        return not self._stop.is_set()

    def _rearm(self, *, arm_by: float | None = None) -> None:
        """Start watching afresh: armed after the next streak of fresh setpoints.

        `arm_by`: the arming timeout runs from this time (clear_fault: a loop whose
        controller is gone faults again instead of idling at zero torque, looking fine);
        None lets it run from the first fresh setpoint (start-up).
        """
        self._armed = False
        self._streak = 0  # periods with a fresh setpoint in a row before the watch arms
        self._first_answer: float | None = arm_by
        self._fresh = False  # the last real-time period had a fresh setpoint

    # lockstep

    def _lockstep_loop(self) -> None:
        tau_applied = self._zeros()
        started = False  # simulated time stands still until the first command
        while not self._stop.is_set():
            if not self._wait_gate():
                return
            stamp = self._joints.stamp_ns()
            self._publish(stamp, tau_applied)
            answered, setpoint = self._wait_command(stamp, started)
            if self._stop.is_set():
                return
            started = True
            if self.latch.active:
                # Latched fault (the plant refuses to step until a reset): offer the state
                # at the republish rate instead of spinning on it.
                if self._guard is not None:
                    self._guard.reset()  # time stands still: the detector starts afresh
                self._stop.wait(self.config.republish_s)
                continue
            if not answered:
                # A controller that has answered before and now leaves a state unanswered
                # for the whole wall-time wait is dead or stalled: latch (zero torque).
                self.zero_torque_periods += 1
                self.missing += 1
                self.fault(
                    FaultCode.COMMAND_MISSING,
                    f"no command for the state at t={stamp / NS_PER_S:.3f} s within "
                    f"{self.config.lockstep_command_wait_s:.2f} s of wall time: the controller "
                    "stopped",
                )
                continue
            else:
                # On the state the command was computed from: the controller's prediction.
                q, qd = self._joints.state()
                tau = evaluate(setpoint, q, qd, self._limit_nm).total_nm
            tau_applied = self._apply(tau)

    def _wait_command(self, stamp: int, started: bool) -> tuple[bool, JointSetpoint]:
        """Wait for the command answering the state `stamp` (lockstep).

        Before the first command ever arrives the wait has no limit: behind the start
        gate (the graph was connected before it opened) each state is published once;
        without it (manual start) the state is offered again every republish_s until
        someone answers. Afterwards the wait ends after lockstep_command_wait_s.
        """
        deadline = time.monotonic() + self.config.lockstep_command_wait_s
        with self._cond:
            while self._cmd_state_ns != stamp and not self._stop.is_set():
                if started:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        break
                    self._cond.wait(remaining)
                elif not self._cond.wait(self.config.republish_s) and not self.config.start_gated:
                    self._cond.release()
                    try:
                        self._publish(stamp, self._zeros())
                    finally:
                        self._cond.acquire()
            return self._cmd_state_ns == stamp, self._cmd

    # real time

    def _realtime_loop(self) -> None:
        period_s = self.config.period_s
        tau_applied = self._zeros()
        if not self._wait_gate():
            return
        next_t = self._clock()
        self._rearm()
        stamp = self._joints.stamp_ns()
        self._publish(stamp, tau_applied)
        while not self._stop.is_set():
            next_t += period_s
            self._sleep_until(next_t)
            if not self.gate_open:
                # Gate closed (end of a recorded run): the joints stand still, no state is
                # published; on reopening the loop starts afresh.
                if not self._wait_gate():
                    return
                next_t = self._clock()
                self._rearm()
                self.monitor.reset()
            now = self._clock()
            lateness = now - next_t
            self.report.period_started(lateness)
            tau = self._realtime_period(now)
            tau_applied = self._apply(tau)
            if lateness > 10 * period_s:  # far behind (machine stalled): resynchronise
                self.report.skipped(int(lateness / period_s))
                next_t = now
            stamp = self._joints.stamp_ns()
            self._publish(stamp, tau_applied)

    def _realtime_period(self, now: float) -> FloatArray:
        """The age and fault rules of one real-time period (see the module docstring).

        Returns the torque to apply for the coming period, judged at `now`: the law on the
        newest state with the newest setpoint, or zeros before the first command, when
        the setpoint has expired, or while a fault is latched.
        """
        with self._cond:
            have = self._cmd_state_ns >= 0
            setpoint = self._cmd
            age = now - self._cmd_made_at if have else math.inf
        fresh = have and not self._rule.expired(age)
        self._fresh = fresh
        if have:
            self.report.setpoint_used(age)
        self._streak = self._streak + 1 if fresh else 0
        if fresh and self._first_answer is None:
            self._first_answer = now
        if not self._armed and self._streak >= self.config.arm_after_periods:
            self._armed = True
            self._log.info(f"loop closed; setpoint-age watch armed after {self._streak} periods")
        elif (
            not self._armed
            and self._first_answer is not None
            and now - self._first_answer > self.config.arm_timeout_s
        ):
            # Setpoints arrive but never stay fresh for long: as unsafe as a dead controller.
            self.fault(
                FaultCode.LOOP_NEVER_CLOSED,
                f"setpoints never stayed fresh for {self.config.arm_after_periods} periods in "
                f"a row within {self.config.arm_timeout_s:.1f} s of the first command (or of "
                "the last clear_fault)",
            )
        if self._armed:
            status = self.monitor.record(age if have else None)
            if not fresh:
                self.fault(
                    FaultCode.SETPOINT_EXPIRED,
                    f"setpoint {age * 1e3:.1f} ms old, beyond command_timeout_s "
                    f"({self.config.command_timeout_s * 1e3:.1f} ms): the controller stopped",
                )
            elif status is DeadlineStatus.FAULT:
                c = self.monitor.counters()
                self.fault(
                    FaultCode.DEADLINE_STREAK,
                    f"setpoint older than deadline_s ({self.monitor.deadline_s * 1e3:.1f} ms) "
                    f"for {c.consecutive_misses} periods in a row ({c.late} late of {c.periods})",
                )
        if self.latch.active or not fresh:
            self.zero_torque_periods += 1
            return self._zeros()
        q, qd = self._joints.state()
        return evaluate(setpoint, q, qd, self._limit_nm, age_s=age, rule=self._rule).total_nm
