"""Hostile inputs to every service and input topic of the real-time loop.

The loop of test_safety (driver, supervisor, controller, real time, holding) is sent
batteries of hostile requests and messages, generated with hypothesis or listed, and
each node must stay alive and be unchanged afterwards:

* services (`test_services_survive_hostile_requests`): /exo/set_mode (any uint8 mode,
  any surrogate-free text, NUL, 10 kB, path-like strings, files that are not scenarios),
  every node's ~/topic_status, the Trigger services that are not legitimate control
  (/exo/reset_faults, /exo/controller/reset_fault, /exo/driver/clear_fault and
  /exo/driver/timing_report, all without a fault to clear), the six parameter services
  of each node (wrong types, NaN, inf, huge arrays, empty and 10 kB strings, undeclared
  names, read-only parameters), the driver's lifecycle services (labels only: see the
  xfail below) and each node's ~/get_type_description. Afterwards: every process alive,
  /exo/set_mode answers "already in HOLD", no supervisor state other than HOLD was
  published, no ERROR and no new fault (same fault code and fault_count) from the driver
  or the controller, torque at the joints, every parameter value as before.
  Left out as legitimate control: /exo/driver/gate, /exo/driver/reset (moves the plant to
  its initial posture), /exo/emergency_stop, set_mode IDLE and FAULT, STEP_TEST or WALK
  naming a usable scenario (or WALK with none), lifecycle deactivate and shutdown, a
  valid value of a run-time parameter (use_sim_time, kp, kd, torque_limit_nm,
  human_gravity_fraction).
* topics (`test_topics_survive_hostile_messages`): junk on /diagnostics (a topic with
  several publishers by design: nothing may change), then hostile messages on the loop's
  input topics /exo/joint_reference and /exo/joint_torque_command for ~2 s each. A
  second publisher there is a second source and faults the graph by design; the check is
  that every process lives, that every fault seen is that second-source fault naming the
  probe, and that once the probe's publisher is gone /exo/reset_faults brings the loop
  back to HOLD with torque. The e-stop state topic is left out (True is a fault).

The last five tests are the bugs this file found, fixed since (each was a strict xfail
until then): a lifecycle transition id that is not one out of the current state killed
the driver, and a parameter type above 9 killed every node (rclpy raised out of its own
service callbacks: every service is now wrapped, exo_core.ros.util.harden_services); a
parameter named '' was accepted and declared (rclpy's check; refused by
exo_core.ros.params); one message of 10 000 joint names blocked the node that checked it
for seconds (a quadratic duplicate check; now refused at once above MAX_MESSAGE_NAMES);
a large scenario file blocked the supervisor, which then faulted the loop (files are
capped at MAX_SCENARIO_BYTES and the transition is checked before the file is read).
"""

from __future__ import annotations

import functools
import math
import os
import random
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from exo_control.bringup.process_group import wait_until
from exo_core import interfaces

from . import fault_cases
from .test_nodes import JOINT_LEVEL, NODES, ROBOT, start_nodes
from .test_safety import RELAXED, Loop, realtime

pytestmark = pytest.mark.integration

IDLE, HOLD, STEP_TEST, WALK, FAULT = range(5)
DRIVER, SUPERVISOR, CONTROLLER = "sim_joint_driver", "trajectory_supervisor", "impedance_controller"
LOOP_NODES = (DRIVER, SUPERVISOR, CONTROLLER)
#: The name each node gives its /diagnostics status.
STATUS_NAME = {
    DRIVER: "exo_sim: sim_joint_driver",
    SUPERVISOR: "exo_control: trajectory_supervisor",
    CONTROLLER: "exo_control: impedance_controller",
}
ERROR = 2
JOINTS = ["hip", "knee", "ankle"]
#: The driver of test_safety's RELAXED loop, more tolerant of a slow machine still: this
#: file checks what hostile inputs do, not the loop's timing (test_safety and
#: bench/loop_timing.py do). While it was written, with other test runs sharing this 2-core
#: machine (load 6 to 8), the loop latched setpoint_expired when idle (the open 0.1-0.35 s
#: stalls of docs/LOOP_TIMING.md), and the controller supervisor_silent during a battery of
#: topic_status calls. So here a setpoint may be 1 s old, and the supervisor and the
#: controller wait 2 s for the node they watch (0.5 s in production). A request that blocks
#: a node still shows: as its slowest answer, which each battery prints, and the
#: scenario-file stall has its own test with the production 0.5 s.
TOLERANT_DRIVER = {
    **RELAXED,
    "command_timeout_s": "1.0",
    "setpoint_hold_s": "0.5",
    "deadline_s": "0.5",
    "max_consecutive_misses": "1000",
}
TOLERANT_SILENCE = {
    "trajectory_supervisor": {"driver_silence_s": "2.0"},
    "impedance_controller": {"supervisor_silence_s": "2.0"},
}
SCENARIOS_DIR = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def fuzz_settings(max_examples: int) -> Any:
    """Hypothesis settings of a battery: no deadline (a graph answers), no example database
    (nothing written into the repository), the fixtures are the graph's by design."""
    return settings(
        max_examples=max_examples,
        deadline=None,
        database=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.filter_too_much,
            HealthCheck.data_too_large,
        ],
    )


#: Text the middleware can carry: any code point but the surrogates.
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=40)
#: 10 kB strings of one character (fast to generate, long enough to break a path).
LONG_TEXT = st.builds(
    lambda c, n: c * n,
    st.characters(blacklist_categories=("Cs",)),
    st.integers(min_value=9_000, max_value=11_000),
)
PATHS = (
    "../../etc/passwd",
    "/etc/passwd",
    "/etc/shadow",
    "/dev/zero",
    "/dev/null",
    "/dev/urandom",
    "/proc/self/mem",
    "/proc/self/environ",
    "/proc/self/cmdline",
    "/proc/self/fd/0",
    "/",
    ".",
    "..",
    "~",
    "/tmp",
    "README.md",
    "README",
    "paper_step.yml",
    "../scenarios/paper_step",
    "paper_step\x00",
    "paper_step/",
    "*",
    "%s%s%s%n",
    "file:///etc/passwd",
)


class Graph:
    """The running loop as the probe sees it: service calls, status, baseline and checks."""

    def __init__(self, group: Any, probe: Any, tolerant_silence: bool = True) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from exo_msgs.msg import SupervisorState

        self.group, self.probe = group, probe
        specs = [
            realtime(("exo_sim", "sim_joint_driver"), **TOLERANT_DRIVER),
            *(
                realtime(
                    ("exo_control", name),
                    **(TOLERANT_SILENCE[name] if tolerant_silence else {}),
                )
                for name in (SUPERVISOR, CONTROLLER)
            ),
        ]
        self.loop = Loop(group, probe, specs)
        self.node = probe.node
        self._clients: dict[str, Any] = {}
        #: (receive time, mode, fault_reason) of every supervisor state.
        self.modes: list[tuple[float, int, str]] = []
        #: (receive time, node, level, fault_code, fault_count, message) of each status.
        self.statuses: list[tuple[float, str, int, str, str, str]] = []
        self.node.create_subscription(
            SupervisorState,
            interfaces.SUPERVISOR_STATE,
            lambda m: self.modes.append((time.monotonic(), int(m.mode), str(m.fault_reason))),
            QoSProfile(
                depth=100,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
            ),
        )
        self.node.create_subscription(
            DiagnosticArray, interfaces.DIAGNOSTICS, self._on_diagnostics, 100
        )
        self.baseline: dict[str, tuple[str, str]] = {}
        #: The slowest answer of a service call since the last check, s.
        self.slowest = 0.0
        self.driver_level = 0

    def _on_diagnostics(self, array: Any) -> None:
        now = time.monotonic()
        for status in array.status:
            for node, name in STATUS_NAME.items():
                if status.name == name and status.hardware_id == node:
                    values = {kv.key: kv.value for kv in status.values}
                    level = status.level[0] if isinstance(status.level, bytes) else status.level
                    self.statuses.append(
                        (
                            now,
                            node,
                            int(level),
                            values.get(interfaces.DIAG_FAULT_CODE, ""),
                            values.get(interfaces.DIAG_FAULT_COUNT, ""),
                            str(status.message),
                        )
                    )

    # -- waiting and calling -------------------------------------------------------------

    def wait(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        wait_until(predicate, timeout_s, what, self.probe.spin, self.group.check_alive)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.probe.spin(0.01)

    def client(self, srv_type: Any, name: str) -> Any:
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv_type, name)
        self.wait(client.service_is_ready, 15.0, f"service {name}")
        return client

    def call_many(
        self, srv_type: Any, name: str, requests: Sequence[Any], window: int = 5
    ) -> list[Any]:
        """Answers to `requests`, `window` in flight at a time (a service's request queue is
        10 deep: a burst beyond it is lost by the middleware, which says nothing of a node)."""
        client = self.client(srv_type, name)
        answers: list[Any] = []
        for i in range(0, len(requests), window):
            t0 = time.monotonic()
            futures = [client.call_async(r) for r in requests[i : i + window]]
            self.wait(lambda fs=futures: all(f.done() for f in fs), 15.0, f"answers of {name}")
            self.slowest = max(self.slowest, time.monotonic() - t0)
            for f in futures:
                assert f.result() is not None, f"{name} gave no response"
                answers.append(f.result())
        return answers

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        return self.call_many(srv_type, name, [request])[0]

    # -- baseline and checks -------------------------------------------------------------

    def newest(self, node: str, after: float = -math.inf) -> Any:
        for status in reversed(self.statuses):
            if status[1] == node and status[0] > after:
                return status
        return None

    def fresh_statuses(self) -> dict[str, Any]:
        """The next status of the driver and of the controller (each publishes at 1 Hz)."""
        t = time.monotonic()
        nodes = (DRIVER, CONTROLLER)
        self.wait(lambda: all(self.newest(n, t) is not None for n in nodes), 5.0, "fresh statuses")
        return {n: self.newest(n, t) for n in nodes}

    def record_baseline(self) -> None:
        # The HOLD answer of /exo/set_mode may come before the state saying so.
        self.wait(
            lambda: self.probe.last_state is not None and self.probe.last_state.mode == HOLD,
            5.0,
            "the supervisor's state HOLD",
        )
        self.wait(lambda: bool(self.modes), 5.0, "the supervisor's state history")
        state = self.probe.last_state
        assert self.loop.torque_flowing()
        fresh = self.fresh_statuses()
        for node, status in fresh.items():
            assert status[2] < ERROR, status
            self.baseline[node] = (status[3], status[4])
        self.driver_level = fresh[DRIVER][2]
        print(
            f"baseline: supervisor {state.mode_name}, driver level {self.driver_level} "
            f"fault {self.baseline[DRIVER]}, controller fault {self.baseline[CONTROLLER]}, "
            "torque flowing"
        )

    def assert_unchanged(self, what: str, since: float, final: bool = False) -> None:
        """Every process alive; HOLD all along and now; no new fault; torque flowing.

        A latched fault is on /diagnostics at once (driver and controller publish it when
        it latches); `final` also waits for the next periodic status of each.
        """
        self.group.check_alive()
        answer = self.probe.call_set_mode(HOLD)
        assert not answer.success and "already in HOLD" in answer.message, (what, answer)
        assert answer.current_mode == HOLD, (what, answer)
        others = [(m, r) for t, m, r in self.modes if t >= since and m != HOLD]
        assert not others, f"{what}: the supervisor left HOLD: {others[:3]}"
        self.spin_for(0.2)  # what is in flight
        if final:
            fresh = self.fresh_statuses()
        else:
            fresh = {n: self.newest(n) for n in (DRIVER, CONTROLLER)}
        errors = [s for s in self.statuses if s[0] >= since and s[2] >= ERROR]
        assert not errors, f"{what}: ERROR statuses {errors[:3]}"
        for node, status in fresh.items():
            assert (status[3], status[4]) == self.baseline[node], (what, node, status)
        t_now = time.monotonic()
        self.wait(
            lambda: bool(self.loop.states) and self.loop.states[-1][0] > t_now,
            5.0,
            "a joint state",
        )
        assert self.loop.torque_flowing(), what
        level = fresh[DRIVER][2]
        slowest, self.slowest = self.slowest, 0.0
        print(
            f"{what} ({t_now - since:.1f} s, slowest answer {slowest:.3f} s): all alive, "
            "HOLD throughout, no fault "
            f"(driver level {level}, baseline "
            f"{self.driver_level}: {fresh[DRIVER][5]!r}), torque flowing"
        )


@pytest.fixture()
def graph(group: Any, probe: Any) -> Graph:
    """The real-time loop, holding, with its baseline recorded."""
    g = Graph(group, probe)
    g.record_baseline()
    return g


# -- /exo/set_mode ---------------------------------------------------------------------


def _usable_scenario(mode: int, scenario: str) -> bool:
    """Whether a STEP_TEST or WALK request would legitimately start (left out).

    rclpy sends a string up to its first NUL (a C string), so "paper_step\x00x" arrives
    as "paper_step": the supervisor is asked for what it receives.
    """
    from exo_control.trajectories import GaitScenario, StepScenario, load_scenario

    scenario = _received(scenario)

    if mode == WALK and scenario == "":
        return True
    if mode not in (STEP_TEST, WALK) or not scenario:
        return False
    try:
        path = Path(scenario)
        if not path.is_file():
            for candidate in (SCENARIOS_DIR / scenario, SCENARIOS_DIR / f"{scenario}.yaml"):
                if candidate.is_file():
                    path = candidate
                    break
            else:
                return False
        loaded = load_scenario(path)
    except Exception:  # anything the supervisor cannot use is part of the battery
        return False
    return isinstance(loaded, StepScenario if mode == STEP_TEST else GaitScenario)


def _excluded(mode: int, scenario: str) -> bool:
    """Requests that legitimately change the mode: IDLE, FAULT, a usable program."""
    return mode in (IDLE, FAULT) or _usable_scenario(mode, scenario)


def _scenario_files(tmp: Path) -> list[str]:
    """Files the supervisor may be pointed at that are not scenarios."""
    (tmp / "latin1.yaml").write_bytes(b"name: \xe9tape\nsteps: []\n")
    (tmp / "empty.yaml").write_text("")
    (tmp / "list.yaml").write_text("- 1\n- 2\n")
    (tmp / "scalar.yaml").write_text("just a string\n")
    (tmp / "bad.yaml").write_text("type: step\nname: [unclosed\n")
    (tmp / "nan.yaml").write_text(
        "type: step\nname: nan\nsegments:\n"
        "  - {duration_s: .nan, hip_deg: .inf, knee_deg: -.inf, ankle_deg: 1e308}\n"
    )
    (tmp / "wrong_types.yaml").write_text("type: step\nname: 7\nrepeat: yes\nsegments: {a: 1}\n")
    (tmp / "beyond_rom.yaml").write_text(
        "type: step\nname: beyond\nsegments:\n"
        "  - {duration_s: 1.0, hip_deg: 170.0, knee_deg: 170.0, ankle_deg: 170.0}\n"
    )
    (tmp / "huge_repeat.yaml").write_text(
        "type: step\nname: huge\nrepeat: 99999999999999999999\nsegments:\n"
        "  - {duration_s: 1.0, hip_deg: 1.0, knee_deg: 1.0, ankle_deg: 1.0}\n"
    )
    (tmp / "gait_bad.yaml").write_text(
        "type: gait\nname: g\ncycle_s: -1\namplitude_scale: .nan\nramp_in_s: 0\n"
    )
    (tmp / "aliases.yaml").write_text(
        "type: step\nname: a\nsegments: &s [*s]\n"  # an undefined alias: invalid YAML
    )
    (tmp / "a_dir.yaml").mkdir()
    os.symlink(tmp / "loop_b", tmp / "loop_a")
    os.symlink(tmp / "loop_a", tmp / "loop_b")
    os.mkfifo(tmp / "fifo.yaml")  # never opened: is_file() is false for a FIFO
    names = [
        "latin1.yaml", "empty.yaml", "list.yaml", "scalar.yaml", "bad.yaml", "nan.yaml",
        "wrong_types.yaml", "beyond_rom.yaml", "huge_repeat.yaml", "gait_bad.yaml",
        "aliases.yaml", "a_dir.yaml", "loop_a", "fifo.yaml",
    ]  # fmt: skip
    return [str(tmp / n) for n in names] + [str(tmp)]


def _check_refused(graph: Graph, mode: int, scenario: str) -> None:
    t0 = time.monotonic()
    answer = graph.probe.call_set_mode(mode, scenario)
    graph.slowest = max(graph.slowest, time.monotonic() - t0)
    shown = (mode, scenario[:60], len(scenario))
    assert not answer.success, (shown, answer.message)
    assert answer.message, shown
    assert answer.previous_mode == HOLD and answer.current_mode == HOLD, (shown, answer)


def _set_mode_battery(graph: Graph, tmp: Path) -> None:
    files = _scenario_files(tmp)

    @fuzz_settings(max_examples=150)
    @given(
        mode=st.integers(min_value=0, max_value=255),
        scenario=st.one_of(TEXT, LONG_TEXT, st.sampled_from(PATHS + tuple(files))),
    )
    def fuzz(mode: int, scenario: str) -> None:
        assume(not _excluded(mode, scenario))
        _check_refused(graph, mode, scenario)

    fuzz()
    # And every listed hostile scenario with every mode that reads it, plus the known
    # scenarios with the wrong mode and the modes that do not exist.
    known = ["paper_step", "walk", str(SCENARIOS_DIR / "paper_step.yaml")]
    explicit = [
        (mode, s)
        for s in (*PATHS, *files, *known, "", "bad\x00name", "x" * 10_000, "é" * 5_000)
        for mode in (HOLD, STEP_TEST, WALK)
    ] + [(mode, s) for s in ("", *known) for mode in (5, 255)]
    listed = [(mode, s) for mode, s in explicit if not _excluded(mode, s)]
    for mode, s in listed:
        _check_refused(graph, mode, s)
    print(f"/exo/set_mode: up to 150 generated and {len(listed)} listed requests refused")


# -- Trigger and TopicStatus services ---------------------------------------------------


def _status_and_trigger_battery(graph: Graph) -> None:
    from std_srvs.srv import Trigger

    from exo_msgs.srv import TopicStatus

    for node in LOOP_NODES:
        answers = graph.call_many(
            TopicStatus, f"/{node}/topic_status", [TopicStatus.Request() for _ in range(60)]
        )
        for a in answers:
            assert a.publisher_topics and a.subscription_topics, (node, a)
            assert len(a.publisher_topics) == len(a.matched_subscriptions) == len(a.published)
            assert len(a.subscription_topics) == len(a.matched_publishers) == len(a.received)
    for name, count, ok, text in (
        (interfaces.RESET_FAULTS, 10, False, "no fault to reset"),
        (interfaces.CONTROLLER_RESET_FAULT, 30, True, "no fault"),
        (interfaces.DRIVER_CLEAR_FAULT, 30, True, "no fault"),
        (interfaces.DRIVER_TIMING_REPORT, 10, True, "sim_joint_driver"),
    ):
        for a in graph.call_many(Trigger, name, [Trigger.Request() for _ in range(count)]):
            assert a.success is ok and text in a.message, (name, a)
    print("topic_status x60 per node, reset_faults, reset_fault, clear_fault, timing_report")


# -- parameter services -----------------------------------------------------------------


@functools.cache
def _ceilings() -> dict[str, list[float]]:
    from exo_core.robot import load_robot

    caps = [j.safe_torque_limit_nm for j in load_robot(ROBOT).joints]
    return {"kp": [300.0, 300.0, 150.0], "kd": [30.0, 30.0, 3.0], "torque_limit_nm": caps}


def _value_of(value: Any) -> Any:
    from rcl_interfaces.msg import ParameterType as T

    return {
        T.PARAMETER_BOOL: lambda: value.bool_value,
        T.PARAMETER_INTEGER: lambda: value.integer_value,
        T.PARAMETER_DOUBLE: lambda: value.double_value,
        T.PARAMETER_STRING: lambda: value.string_value,
        T.PARAMETER_BYTE_ARRAY: lambda: list(value.byte_array_value),
        T.PARAMETER_BOOL_ARRAY: lambda: list(value.bool_array_value),
        T.PARAMETER_INTEGER_ARRAY: lambda: list(value.integer_array_value),
        T.PARAMETER_DOUBLE_ARRAY: lambda: list(value.double_array_value),
        T.PARAMETER_STRING_ARRAY: lambda: list(value.string_array_value),
    }.get(value.type, lambda: None)()


def _received(text: str) -> str:
    """What a node receives of a string: rclpy sends it up to its first NUL (a C string)."""
    return text.split("\x00", 1)[0]


def _legitimate(descriptors: dict[str, Any], name: str, value: Any) -> bool:
    """Whether setting `name` to `value` may be accepted (then it is left out)."""
    name = _received(name)
    if name == "":
        return True  # accepted: test_an_undeclared_parameter_named_empty_is_refused
    d = descriptors.get(name)
    if d is None or d.read_only or value.type != d.type:
        return False  # undeclared, read-only, wrong type or NOT_SET: must be refused
    v = _value_of(value)
    if name == "human_gravity_fraction":
        return math.isfinite(v) and 0.0 <= v <= 1.0
    ceilings = _ceilings().get(name)
    if ceilings is not None:
        return len(v) == 3 and all(
            math.isfinite(x) and 0.0 <= x <= c for x, c in zip(v, ceilings, strict=True)
        )
    return True  # use_sim_time, or a run-time parameter this file does not know


def _hostile_values(huge: bool) -> list[Any]:
    """One hostile value of every type and several of each (listed battery); `huge`: and
    arrays of 100 000 elements."""
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue as V

    nan, inf = float("nan"), float("inf")
    doubles = [nan, inf, -inf, 1e308, -1e308, -1.0, -0.001, 0.0, 5e-324, 1e9]
    out = [V(type=T.PARAMETER_NOT_SET)]
    out += [V(type=T.PARAMETER_BOOL, bool_value=b) for b in (True, False)]
    out += [V(type=T.PARAMETER_INTEGER, integer_value=i) for i in (-(2**63), -1, 0, 2**63 - 1)]
    out += [V(type=T.PARAMETER_DOUBLE, double_value=d) for d in doubles]
    out += [
        V(type=T.PARAMETER_STRING, string_value=s)
        for s in ("", "x" * 10_000, "bad\x00name", "../../etc/passwd", "realtime ", "ü€😀")
    ]
    out += [
        V(type=T.PARAMETER_BYTE_ARRAY, byte_array_value=[b"\x00", b"\xff"]),
        V(type=T.PARAMETER_BOOL_ARRAY, bool_array_value=[True] * 3),
        V(type=T.PARAMETER_INTEGER_ARRAY, integer_array_value=[80, 80, 50]),
        V(type=T.PARAMETER_STRING_ARRAY, string_array_value=["1", "2", "3"]),
        V(type=T.PARAMETER_STRING_ARRAY, string_array_value=[]),
    ]
    out += [
        V(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=a)
        for a in (
            [],
            [80.0],
            [80.0, 80.0],
            [80.0, 80.0, 50.0, 1.0],
            [nan, 80.0, 50.0],
            [80.0, inf, 50.0],
            [80.0, 80.0, -inf],
            [-1.0, 80.0, 50.0],
            [1e308, 1e308, 1e308],
            [1e4, 1e4, 1e4],
        )
    ]
    if huge:
        out += [
            V(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0] * 100_000),
            V(type=T.PARAMETER_STRING_ARRAY, string_array_value=["x"] * 100_000),
        ]
    return out


HOSTILE_NAMES = (
    "/",
    ".",
    "..",
    "kp.",
    ".kp",
    "kp ",
    "KP",
    "kp\x00",
    "use_sim_time.x",
    "qos_overrides./exo/joint_states.publisher.depth",
    "x" * 10_000,
    "ü€😀",
    "robot_file/../..",
)


def _value_strategy() -> Any:
    """A ParameterValue of any of the ten types, with hostile content for that type."""
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue

    doubles = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1.0, 0.0, 5e-324]),
    )
    ints = st.integers(min_value=-(2**63), max_value=2**63 - 1)
    texts = st.one_of(TEXT, LONG_TEXT)
    huge = st.integers(min_value=10_000, max_value=100_000)
    fields = {
        T.PARAMETER_BOOL: ("bool_value", st.booleans()),
        T.PARAMETER_INTEGER: ("integer_value", ints),
        T.PARAMETER_DOUBLE: ("double_value", doubles),
        T.PARAMETER_STRING: ("string_value", texts),
        T.PARAMETER_BYTE_ARRAY: (
            "byte_array_value",
            st.lists(st.binary(min_size=1, max_size=1), max_size=8),
        ),
        T.PARAMETER_BOOL_ARRAY: ("bool_array_value", st.lists(st.booleans(), max_size=8)),
        T.PARAMETER_INTEGER_ARRAY: ("integer_array_value", st.lists(ints, max_size=8)),
        T.PARAMETER_DOUBLE_ARRAY: (
            "double_array_value",
            st.one_of(st.lists(doubles, max_size=6), huge.map(lambda n: [math.nan] * n)),
        ),
        T.PARAMETER_STRING_ARRAY: ("string_array_value", st.lists(texts, max_size=6)),
    }

    def of_type(kind: int) -> Any:
        if kind not in fields:
            return st.just(ParameterValue(type=kind))  # NOT_SET
        field, values = fields[kind]
        return values.map(lambda v: ParameterValue(type=kind, **{field: v}))

    # Types above 9 kill the node: test_set_parameters_refuses_an_unknown_parameter_type.
    return st.integers(min_value=0, max_value=9).flatmap(of_type)


def _parameter_battery(graph: Graph, node_name: str) -> None:
    """Hostile values through rclpy's AsyncParameterClient: each refused with a reason."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(graph.node, node_name)
    graph.wait(client.services_are_ready, 15.0, f"the parameter services of {node_name}")

    def done(future: Any) -> Any:
        t0 = time.monotonic()
        graph.wait(future.done, 15.0, f"an answer of {node_name}'s parameter services")
        graph.slowest = max(graph.slowest, time.monotonic() - t0)
        assert future.result() is not None, node_name
        return future.result()

    names = list(done(client.list_parameters()).result.names)
    assert names, node_name
    before = list(done(client.get_parameters(names)).values)
    descriptors = {d.name: d for d in done(client.describe_parameters(names)).descriptors}
    refused = [0]

    def set_all(params: list[Any]) -> None:
        params = [p for p in params if not _legitimate(descriptors, p.name, p.value)]
        if not params:
            return
        results = done(client.set_parameters(params)).results
        assert len(results) == len(params), node_name
        for p, r in zip(params, results, strict=True):
            shown = (node_name, p.name[:40], p.value.type, repr(_value_of(p.value))[:80])
            assert not r.successful, f"accepted: {shown}"
            assert r.reason, f"refused without a reason: {shown}"
        refused[0] += len(params)

    # Listed: every hostile value on every run-time parameter and every array parameter
    # (huge arrays too), on one read-only parameter of each type and on hostile names (the
    # other read-only parameters get the generated ones below: one refusal for them all).
    hostile = _hostile_values(huge=False)
    with_huge = _hostile_values(huge=True)
    first_of_type: dict[int, str] = {}
    for name in names:
        first_of_type.setdefault(descriptors[name].type, name)
    for name in [*names, *HOSTILE_NAMES]:
        d = descriptors.get(name)
        if d is not None and d.read_only and first_of_type[d.type] != name:
            continue
        array = d is not None and d.type == ParameterType.PARAMETER_DOUBLE_ARRAY
        set_all([ParameterMsg(name=name, value=v) for v in (with_huge if array else hostile)])

    # Generated: requests of up to 6 parameters, declared or not, any type and content.
    name_strategy = st.one_of(st.sampled_from(names), st.sampled_from(HOSTILE_NAMES), TEXT)

    @fuzz_settings(max_examples=60)
    @given(
        st.lists(
            st.builds(ParameterMsg, name=name_strategy, value=_value_strategy()),
            min_size=1,
            max_size=6,
        )
    )
    def fuzz(params: list[Any]) -> None:
        set_all(params)

    fuzz()

    # Deleting a declared parameter (type NOT_SET) is refused too.
    for r in done(client.delete_parameters(names)).results:
        assert not r.successful and r.reason, (node_name, r)
    # Atomic: a valid change together with a hostile one changes nothing.
    if node_name == CONTROLLER:
        mixed = [
            Parameter("kp", value=[60.0, 70.0, 40.0]),
            Parameter("kd", value=[12.0, float("nan"), 2.0]),
        ]
        result = done(client.set_parameters_atomically(mixed)).result
        assert not result.successful and result.reason, result
    atomic = [ParameterMsg(name=n, value=v) for n in names[:3] for v in hostile[:4]]
    result = done(client.set_parameters_atomically(atomic)).result
    assert not result.successful and result.reason, result

    # The read side with hostile names: answered (empty where a name is unknown).
    bad_names = [*HOSTILE_NAMES, "", "nope", *(f"n{i}" for i in range(2000))]
    done(client.get_parameters(bad_names))
    done(client.get_parameter_types(bad_names))
    done(client.describe_parameters(bad_names))
    for prefixes, depth in (([], 2**64 - 1), (list(HOSTILE_NAMES), 1), ([""] * 100, 0)):
        done(client.list_parameters(prefixes, depth))

    assert list(done(client.get_parameters(names)).values) == before, (
        f"{node_name}: parameter values changed"
    )
    now = list(done(client.list_parameters()).result.names)
    assert now == names, f"{node_name}: the set of parameters changed"
    print(f"{node_name}: {refused[0]} hostile parameter values refused, values unchanged")


# -- lifecycle and type description services ---------------------------------------------


def _lifecycle_and_type_battery(graph: Graph) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import (
        ChangeState,
        GetAvailableStates,
        GetAvailableTransitions,
        GetState,
    )
    from type_description_interfaces.srv import GetTypeDescription

    prefix = f"/{DRIVER}/"
    for srv, name in (
        (GetState, "get_state"),
        (GetAvailableStates, "get_available_states"),
        (GetAvailableTransitions, "get_available_transitions"),
        (GetAvailableTransitions, "get_transition_graph"),
    ):
        graph.call_many(srv, prefix + name, [srv.Request() for _ in range(20)])
    assert graph.call(GetState, prefix + "get_state", GetState.Request()).current_state.label == (
        "active"
    )
    # A label that is not a transition out of `active` must be refused. (An id that is
    # not one kills the driver: test_lifecycle_change_state_refuses_an_invalid_transition;
    # an empty label means "use the id", so it is left out here.)
    labels = [
        "configure", "activate", "cleanup", "unconfigured_shutdown", "destroy", "create",
        "DEACTIVATE", "deactivate ", "shutdown\x01", "x" * 10_000, "ü€😀", "on_error",
        "transition_success", "error", "failure",
    ]  # fmt: skip
    requests = [
        ChangeState.Request(transition=Transition(id=i, label=label))
        for label in labels
        for i in (0, 1, 4, 7, 255)
    ]
    for a in graph.call_many(ChangeState, prefix + "change_state", requests):
        assert not a.success
    assert graph.call(GetState, prefix + "get_state", GetState.Request()).current_state.label == (
        "active"
    )
    type_requests = [
        GetTypeDescription.Request(type_name=n, type_hash=h, include_type_sources=src)
        for n, h in (
            ("", ""),
            ("x" * 10_000, "RIHS01_" + "0" * 64),
            ("sensor_msgs/msg/JointState", "RIHS01_"),
            ("sensor_msgs/msg/JointState", "RIHS01_" + "g" * 64),
            ("exo_msgs/srv/SetMode", "RIHS99_" + "0" * 64),
            ("../../etc/passwd", "x" * 10_000),
            ("ü€😀", "RIHS01_" + "f" * 64),
        )
        for src in (False, True)
    ]
    for node in LOOP_NODES:
        for a in graph.call_many(
            GetTypeDescription, f"/{node}/get_type_description", type_requests
        ):
            assert not a.successful and a.failure_reason, (node, a)
    print("lifecycle: get services x20, 75 invalid labels refused; type description refused")


def test_services_survive_hostile_requests(graph: Graph, tmp_path: Path) -> None:
    t0 = time.monotonic()
    since = time.monotonic()
    _set_mode_battery(graph, tmp_path)
    graph.assert_unchanged("/exo/set_mode", since)
    since = time.monotonic()
    _status_and_trigger_battery(graph)
    graph.assert_unchanged("topic_status and Trigger services", since)
    for node in LOOP_NODES:
        since = time.monotonic()
        _parameter_battery(graph, node)
        graph.assert_unchanged(f"{node} parameter services", since)
    since = time.monotonic()
    _lifecycle_and_type_battery(graph)
    graph.assert_unchanged("lifecycle and type description services", since, final=True)
    print(f"service batteries: {time.monotonic() - t0:.1f} s")


# -- topics ----------------------------------------------------------------------------


def _stamp(sec: int, nanosec: int = 0) -> Any:
    from builtin_interfaces.msg import Time

    return Time(sec=sec, nanosec=nanosec)


#: Names in the longest name list of the topic batteries (10 000 distinct names have
#: their own test, test_many_joint_names_do_not_stall_a_node).
MANY_NAMES = 300
#: Stamps no state ever had: zero, far future, negative, beyond a second of nanoseconds.
BAD_STAMPS = ((0, 0), (2**31 - 1, 999_999_999), (-(2**31), 0), (-1, 999_999_999), (1, 2**32 - 1))


def _hostile_references(rng: random.Random) -> list[Any]:
    from exo_msgs.msg import JointReference

    nan, inf = float("nan"), float("inf")
    out = []

    def ref(names: list[str], pos: list[float], vel: Any = None, acc: Any = None) -> Any:
        msg = JointReference(name=names, position=pos)
        msg.velocity = vel if vel is not None else [0.0] * len(pos)
        msg.acceleration = acc if acc is not None else [0.0] * len(pos)
        return msg

    out += [
        ref(["toe", "heel", "x"], [0.0, 0.0, 0.0]),
        ref(["hip", "hip", "knee"], [0.0, 0.0, 0.0]),
        ref(["", "", ""], [0.0, 0.0, 0.0]),
        ref(["hip\x00", "knee", "ankle"], [0.0, 0.0, 0.0]),
        ref(["ü€😀", "knee", "ankle"], [0.0, 0.0, 0.0]),
        ref([f"j{i}" for i in range(MANY_NAMES)], [0.0] * MANY_NAMES),
        ref(JOINTS * (MANY_NAMES // 3), [0.0] * (MANY_NAMES // 3 * 3)),
        ref(JOINTS, [0.0, 0.0]),
        ref(JOINTS, []),
        ref(JOINTS, [0.0] * 4),
        ref(JOINTS[:2], [0.0, 0.0]),
        ref(JOINTS, [0.0] * 3, vel=[0.0]),
        ref(JOINTS, [0.0] * 3, acc=[0.0] * 7),
        ref([], [0.0, 0.0, 0.0]),
        ref(JOINTS, [nan, 0.0, 0.0]),
        ref(JOINTS, [inf, -inf, 0.0]),
        ref(JOINTS, [1e308, -1e308, 1e308]),
        ref(JOINTS, [0.0] * 3, vel=[nan, inf, -1e308]),
        ref(JOINTS, [3.0, -3.0, 3.0]),  # beyond the range of motion
        ref(JOINTS, [0.0] * 3, vel=[1e3, 0.0, 0.0]),  # faster than the joint
    ]
    for _ in range(20):
        n = rng.choice([0, 1, 3, 3, 3, 5])
        out.append(
            ref(
                [rng.choice([*JOINTS, "", "x"]) for _ in range(n)],
                [rng.choice([nan, inf, -inf, 1e308, rng.uniform(-1e6, 1e6)]) for _ in range(n)],
            )
        )
    for i, msg in enumerate(out):  # every stamp a state could never have had
        msg.header.stamp = _stamp(*BAD_STAMPS[i % len(BAD_STAMPS)])
    # Valid content, stamps no state had.
    for sec, nanosec in BAD_STAMPS:
        msg = ref(JOINTS, [0.0, 0.0, 0.0])
        msg.header.stamp = _stamp(sec, nanosec)
        out.append(msg)
    return out


def _hostile_commands(rng: random.Random) -> list[tuple[Any, bool]]:
    """(command, whether to stamp it with the newest state the driver published)."""
    from exo_msgs.msg import JointTorqueCommand

    nan, inf = float("nan"), float("inf")
    zeros = [0.0, 0.0, 0.0]
    level = {k: list(v) for k, v in JOINT_LEVEL.items()}

    def cmd(names: list[str], effort: list[float], **fields: Any) -> Any:
        return JointTorqueCommand(name=names, effort=effort, **fields)

    out: list[tuple[Any, bool]] = []
    real_stamp = [
        cmd(JOINTS, [nan, 0.0, 0.0]),
        cmd(JOINTS, [inf, -inf, 0.0]),
        cmd(JOINTS, [0.0, 0.0]),
        cmd(JOINTS, []),
        cmd(["hip", "hip", "knee"], zeros),
        cmd(["", "", ""], zeros),
        cmd(["toe", "knee", "ankle"], zeros),
        cmd([f"j{i}" for i in range(MANY_NAMES)], [0.0] * MANY_NAMES),
        cmd(JOINTS * (MANY_NAMES // 3), [0.0] * (MANY_NAMES // 3 * 3)),
        cmd([], zeros),
        cmd(JOINTS, zeros, **{**level, "stiffness": [nan, 80.0, 50.0]}),
        cmd(JOINTS, zeros, **{**level, "stiffness": [-1.0, 80.0, 50.0]}),
        cmd(JOINTS, zeros, **{**level, "damping": [12.0, 12.0]}),
        cmd(JOINTS, zeros, **{**level, "damping": [inf, 12.0, 2.0]}),
        cmd(JOINTS, zeros, **{**level, "effort_limit": []}),
        cmd(JOINTS, zeros, **{**level, "effort_limit": [nan, 60.0, 30.0]}),
        cmd(JOINTS, zeros, **{**level, "position": [nan, 0.0, 0.0]}),
        cmd(JOINTS, zeros, **{**level, "velocity": [0.0, 1e308 * 10, 0.0]}),
        cmd(JOINTS, zeros, **{**level, "effort_feedforward": [0.0] * 10_000}),
        cmd(JOINTS, zeros, position=zeros),  # one joint-level array of six
    ]
    out += [(c, True) for c in real_stamp]
    for _ in range(20):
        n = rng.choice([0, 2, 3, 3, 4])
        out.append(
            (
                cmd(
                    [rng.choice([*JOINTS, "", "x"]) for _ in range(n)],
                    [rng.choice([nan, inf, -inf, rng.uniform(-1e9, 1e9)]) for _ in range(n)],
                ),
                True,
            )
        )
    # Well-formed commands, even huge ones, for states the driver never published.
    for i, (sec, nanosec) in enumerate(BAD_STAMPS):
        effort = [[1e308, -1e308, 1e308], [100.0, 100.0, 100.0], zeros][i % 3]
        c = cmd(JOINTS, effort)
        c.state_stamp = _stamp(sec, nanosec)
        out.append((c, False))
    c = cmd(JOINTS, [100.0, -100.0, 100.0])
    c.state_stamp = _stamp(int(time.time()) + 3600)  # an hour ahead of the driver's clock
    out.append((c, False))
    return out


def _hostile_diagnostics(rng: random.Random) -> list[Any]:
    """Statuses the supervisor must ignore: no ERROR of a loop role, no gate of a driver."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def status(level: int, name: str, values: dict[str, str], message: str = "") -> Any:
        return DiagnosticStatus(
            level=bytes([level]),
            name=name,
            message=message,
            hardware_id=rng.choice(["", "x" * 1000, "ü€😀"]),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )

    roles = ["", "recorder", "JOINT_DRIVER", "joint driver", "controller ", "joint_driver_2"]
    counts = ["", "abc", "-1", "1e9", "9" * 400, "٣", "nan", " 7 "]
    out = []
    for i in range(40):
        role = roles[i % len(roles)]
        values = {
            interfaces.DIAG_ROLE: role,
            interfaces.DIAG_FAULT_COUNT: counts[i % len(counts)],
            interfaces.DIAG_FAULT_CODE: rng.choice(["", "second_source", "x" * 500]),
        }
        if role not in interfaces.LOOP_ROLES:
            values[interfaces.DIAG_GATE] = rng.choice(["closed", "open", ""])
        level = rng.choice([0, 1, 2, 3, 4, 255])
        out.append(
            DiagnosticArray(
                status=[status(level, rng.choice([*STATUS_NAME.values(), "", "x"]), values)]
            )
        )
    # A loop role with a level other than ERROR, odd counts and keys, and big arrays.
    for role in interfaces.LOOP_ROLES:
        for level in (0, 1, 3, 4, 255):
            out.append(
                DiagnosticArray(
                    status=[
                        status(
                            level,
                            "",
                            {
                                interfaces.DIAG_ROLE: role,
                                interfaces.DIAG_FAULT_COUNT: "abc",
                                interfaces.DIAG_FAULT_CODE: "emergency_stop",
                            },
                            "x" * 10_000,
                        )
                    ]
                )
            )
    out.append(DiagnosticArray(status=[status(0, "s", {}) for _ in range(2000)]))
    out.append(DiagnosticArray(status=[status(2, "", {f"k{i}": "v" for i in range(10_000)})]))
    out.append(DiagnosticArray())
    return out


def _fault_is_second_source(graph: Graph, since: float, me: str) -> None:
    """Every fault seen since `since` is the second-source fault, naming the probe."""
    faults = [r for t, m, r in graph.modes if t >= since and m == FAULT]
    assert faults, "the second source was not a fault"
    for reason in faults:
        assert "second source" in reason or "second_source" in reason, reason
        assert me in reason, f"the fault does not name the probe {me}: {reason}"
    codes = {
        (s[1], s[3])
        for s in graph.statuses
        if s[0] >= since and s[2] >= ERROR and s[1] in (DRIVER, CONTROLLER)
    }
    assert all(code == "second_source" for _, code in codes), codes
    print(f"  fault: {faults[0]!r}; latched by the driver/controller: {sorted(codes)}")


def _recover(graph: Graph, topic: str, t_gone: float) -> None:
    """The probe's publisher is gone: /exo/reset_faults takes the loop back to HOLD."""
    node = graph.node
    graph.wait(lambda: node.count_publishers(topic) == 1, 10.0, f"the probe off {topic}")
    answers: list[str] = []

    def reset() -> bool:
        res = graph.probe.reset_faults()
        answers.append(res.message)
        if not res.success:
            graph.spin_for(0.2)
        return bool(res.success)

    graph.wait(reset, 15.0, "/exo/reset_faults accepted")
    t_reset = time.monotonic()
    graph.wait(
        lambda: graph.probe.last_state is not None and graph.probe.last_state.mode == HOLD,
        5.0,
        "HOLD after the reset",
    )
    graph.wait(
        lambda: any(t > t_reset and any(e != 0.0 for e in m.effort) for t, m in graph.loop.states),
        5.0,
        "torque after the reset",
    )
    graph.wait(
        lambda: all(
            (s := graph.newest(n, t_reset)) is not None and s[2] < ERROR
            for n in (DRIVER, CONTROLLER)
        ),
        5.0,
        "driver and controller below ERROR",
    )
    graph.group.check_alive()
    print(
        f"  recovered: reset accepted after {len(answers)} tries, "
        f"{t_reset - t_gone:.2f} s after the probe's publisher went ({answers[-1]!r})"
    )


def _publish_for(graph: Graph, pub: Any, messages: Callable[[int], Any], seconds: float) -> int:
    """Publish `messages(i)` at about 100 Hz for `seconds` while the loop runs."""
    end = time.monotonic() + seconds
    i = 0
    while time.monotonic() < end:
        pub.publish(messages(i))
        i += 1
        graph.probe.spin(0.0)
        graph.spin_for(0.01)
    graph.group.check_alive()
    return i


def test_topics_survive_hostile_messages(graph: Graph) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from exo_core.ros import util as ros_util
    from exo_msgs.msg import JointReference, JointTorqueCommand

    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    print(f"random seed {seed}")
    node = graph.node
    me = node.get_name()
    t0 = time.monotonic()

    # /diagnostics has several publishers by design: junk there changes nothing.
    since = time.monotonic()
    diags = _hostile_diagnostics(rng)
    pub = node.create_publisher(DiagnosticArray, interfaces.DIAGNOSTICS, 10)
    n = _publish_for(graph, pub, lambda i: diags[i % len(diags)], 2.0)
    node.destroy_publisher(pub)
    print(f"/diagnostics: {n} junk arrays")
    graph.assert_unchanged("/diagnostics junk", since)

    # The loop's inputs: a second source, a fault by design, and a reset once it is gone.
    refs = _hostile_references(rng)
    since = time.monotonic()
    pub = node.create_publisher(JointReference, interfaces.JOINT_REFERENCE, ros_util.LOOP_QOS)
    n = _publish_for(graph, pub, lambda i: refs[i % len(refs)], 2.0)
    graph.wait(lambda: graph.loop.supervisor_faulted(), 5.0, "the second-source fault")
    node.destroy_publisher(pub)
    t_gone = time.monotonic()
    print(f"{interfaces.JOINT_REFERENCE}: {n} hostile references")
    _fault_is_second_source(graph, since, me)
    _recover(graph, interfaces.JOINT_REFERENCE, t_gone)

    commands = _hostile_commands(rng)

    def command(i: int) -> Any:
        msg, real = commands[i % len(commands)]
        if real and graph.loop.states:
            msg.state_stamp = graph.loop.states[-1][1].header.stamp
        return msg

    since = time.monotonic()
    pub = node.create_publisher(
        JointTorqueCommand, interfaces.JOINT_TORQUE_COMMAND, ros_util.LOOP_QOS
    )
    n = _publish_for(graph, pub, command, 2.0)
    graph.wait(lambda: graph.loop.supervisor_faulted(), 5.0, "the second-source fault")
    node.destroy_publisher(pub)
    t_gone = time.monotonic()
    print(f"{interfaces.JOINT_TORQUE_COMMAND}: {n} hostile commands")
    _fault_is_second_source(graph, since, me)
    _recover(graph, interfaces.JOINT_TORQUE_COMMAND, t_gone)

    graph.group.check_alive()
    answer = graph.probe.call_set_mode(HOLD)
    assert not answer.success and "already in HOLD" in answer.message, answer
    print(f"topic batteries: {time.monotonic() - t0:.1f} s")
    fault_cases.record("malformed_flood", None, "second-source fault only, then reset to HOLD")


# -- bugs found by this file, fixed: each test failed before its fix --------------------


def _quiet_nodes(group: Any, probe: Any) -> None:
    """The three lockstep nodes, the driver behind its closed start gate.

    It publishes no state, so no node publishes on the loop's topics (nothing runs, and
    a sample of the probe's is the only one on its topic: a loop's own samples would
    overwrite it in the depth-1 readers).
    """
    driver = NODES[("exo_sim", "sim_joint_driver")]
    gated = driver.__class__(
        **{**driver.__dict__, "parameters": {**driver.parameters, "start_gated": "true"}}
    )
    start_nodes(group, probe, [gated, *(NODES[k] for k in sorted(NODES) if k[1] != DRIVER)])


def _answer_or_death(group: Any, probe: Any, future: Any, name: str, timeout_s: float) -> Any:
    """The answer of `future`, or None once process `name` has exited (or after timeout)."""
    proc = next(p for p in group.processes if p.spec.name == name)
    end = time.monotonic() + timeout_s
    while not future.done() and proc.returncode is None and time.monotonic() < end:
        probe.spin(0.02)
    return future.result() if future.done() else None


def _exit_report(group: Any, name: str) -> str:
    proc = next(p for p in group.processes if p.spec.name == name)
    proc.streamer.join(timeout=2.0)
    return f"{name} exited with code {proc.returncode}; its last output:\n{proc.streamer.tail(30)}"


def test_lifecycle_change_state_refuses_an_invalid_transition(group: Any, probe: Any) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    start_nodes(group, probe, [NODES[("exo_sim", "sim_joint_driver")]])
    change = probe.node.create_client(ChangeState, f"/{DRIVER}/change_state")
    get = probe.node.create_client(GetState, f"/{DRIVER}/get_state")
    wait_until(
        lambda: change.service_is_ready() and get.service_is_ready(),
        30.0,
        "the lifecycle services",
        probe.spin,
        group.check_alive,
    )
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE, 200):
        request = ChangeState.Request(transition=Transition(id=transition))
        answer = _answer_or_death(group, probe, change.call_async(request), DRIVER, 10.0)
        assert answer is not None, f"transition {transition}: " + _exit_report(group, DRIVER)
        assert not answer.success, transition
    state = _answer_or_death(group, probe, get.call_async(GetState.Request()), DRIVER, 10.0)
    assert state is not None and state.current_state.label == "active"


def test_set_parameters_refuses_an_unknown_parameter_type(group: Any, probe: Any) -> None:
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterValue
    from rcl_interfaces.srv import SetParameters

    _quiet_nodes(group, probe)
    problems = []
    for name in LOOP_NODES:
        client = probe.node.create_client(SetParameters, f"/{name}/set_parameters")
        wait_until(client.service_is_ready, 30.0, f"/{name}/set_parameters", probe.spin)
        request = SetParameters.Request(
            parameters=[ParameterMsg(name="use_sim_time", value=ParameterValue(type=42))]
        )
        answer = _answer_or_death(group, probe, client.call_async(request), name, 10.0)
        if answer is None:
            problems.append(_exit_report(group, name))
        elif answer.results[0].successful or not answer.results[0].reason:
            problems.append(f"{name}: {answer}")
    assert not problems, "\n".join(problems)


def test_an_undeclared_parameter_named_empty_is_refused(group: Any, probe: Any) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    start_nodes(group, probe, [NODES[("exo_control", "trajectory_supervisor")]])
    client = AsyncParameterClient(probe.node, SUPERVISOR)
    wait_until(client.services_are_ready, 30.0, "the parameter services", probe.spin)

    def call(future: Any) -> Any:
        wait_until(future.done, 10.0, "the parameter service", probe.spin, group.check_alive)
        return future.result()

    before = list(call(client.list_parameters()).result.names)
    result = call(client.set_parameters([Parameter("", value=1.0)])).results[0]
    after = list(call(client.list_parameters()).result.names)
    assert after == before, f"parameters declared: {sorted(set(after) - set(before))}"
    assert not result.successful and result.reason


def test_many_joint_names_do_not_stall_a_node(group: Any, probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from exo_core.ros import util as ros_util
    from exo_msgs.msg import JointReference, JointTorqueCommand
    from exo_msgs.srv import TopicStatus

    _quiet_nodes(group, probe)
    names = [f"j{i}" for i in range(10_000)]
    zeros = [0.0] * len(names)
    # What each node answers meanwhile: the driver its e-stop (the same executor thread).
    cases = {
        DRIVER: (JointTorqueCommand, interfaces.JOINT_TORQUE_COMMAND,
                 JointTorqueCommand(name=names, effort=zeros),
                 Trigger, interfaces.EMERGENCY_STOP),
        CONTROLLER: (JointReference, interfaces.JOINT_REFERENCE,
                     JointReference(name=names, position=zeros),
                     TopicStatus, f"/{CONTROLLER}/topic_status"),
        SUPERVISOR: (JointState, interfaces.JOINT_STATES, JointState(name=names, position=zeros),
                     TopicStatus, f"/{SUPERVISOR}/topic_status"),
    }  # fmt: skip
    pubs, clients = {}, {}
    for name, (msg_type, topic, _, srv_type, service) in cases.items():
        pubs[name] = probe.node.create_publisher(msg_type, topic, ros_util.LOOP_QOS)
        clients[name] = (probe.node.create_client(srv_type, service), srv_type)
    wait_until(
        lambda: all(
            clients[n][0].service_is_ready() and pubs[n].get_subscription_count() > 0 for n in cases
        ),
        30.0,
        "the services and the subscriptions",
        probe.spin,
        group.check_alive,
    )
    # Each node says on /diagnostics (1 Hz) that it refused the message: until all three
    # did, each is asked again and again, and its slowest answer kept.
    refused: set[str] = set()
    signs = {
        DRIVER: ("last_rejection", "joint names"),
        CONTROLLER: ("last_refusal", "joint names"),
        SUPERVISOR: ("refused_states", ""),
    }

    def on_diagnostics(array: Any) -> None:
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            sign = signs.get(status.hardware_id)
            if (
                sign is not None
                and sign[1] in values.get(sign[0], "")
                and (values.get(sign[0]) not in ("", "0"))
            ):
                refused.add(status.hardware_id)

    probe.node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS, on_diagnostics, 50)
    for name, (_, _, msg, _, _) in cases.items():
        pubs[name].publish(msg)
    # One request in flight to each node at all times: its slowest answer is how long it
    # was blocked (a node is asked again the moment it answers).
    worst = dict.fromkeys(cases, 0.0)
    in_flight: dict[str, tuple[Any, float]] = {}
    answers_after_refusal = dict.fromkeys(cases, 0)
    deadline = time.monotonic() + 60.0
    last_sent = time.monotonic()
    while min(answers_after_refusal.values()) < 2 and time.monotonic() < deadline:
        if time.monotonic() - last_sent > 0.5:  # again to whoever has not said it refused
            last_sent = time.monotonic()
            for name, (_, _, msg, _, _) in cases.items():
                if name not in refused:
                    pubs[name].publish(msg)
        for name, (client, srv_type) in clients.items():
            pending = in_flight.get(name)
            if pending is not None and not pending[0].done():
                continue
            if pending is not None:
                worst[name] = max(worst[name], time.monotonic() - pending[1])
                if name in refused:
                    answers_after_refusal[name] += 1
            in_flight[name] = (client.call_async(srv_type.Request()), time.monotonic())
        probe.spin(0.01)
        dead = [p.spec.name for p in group.processes if p.returncode is not None]
        assert not dead, _exit_report(group, dead[0])
    for name, (future, t0) in in_flight.items():  # still waiting: as slow as that
        if not future.done():
            worst[name] = max(worst[name], time.monotonic() - t0)
    assert refused == set(cases), f"no refusal reported by {set(cases) - refused}"
    latencies = {n: round(t, 2) for n, t in worst.items()}
    print(f"slowest answer after one message of 10 000 joint names, s: {latencies}")
    assert all(t < 0.5 for t in latencies.values()), latencies


def test_a_slow_scenario_file_does_not_fault_the_loop(
    group: Any, probe: Any, tmp_path: Path
) -> None:
    graph = Graph(group, probe, tolerant_silence=False)  # the production 0.5 s limits
    graph.record_baseline()
    segment = "  - {duration_s: 1.0, hip_deg: 0.0, knee_deg: 0.0, ankle_deg: 0.0}\n"
    big = tmp_path / "big.yaml"
    big.write_text("type: step\nname: big\nsegments:\n" + segment * 2000)
    since = time.monotonic()
    answer = graph.probe.call_set_mode(HOLD, str(big), timeout_s=30.0)
    took = time.monotonic() - since
    assert not answer.success and "already in HOLD" in answer.message, answer
    graph.spin_for(1.0)
    graph.group.check_alive()
    faults = [r for t, m, r in graph.modes if t >= since and m != HOLD]
    print(f"set_mode HOLD with a {big.stat().st_size} B scenario: answered after {took:.2f} s")
    assert not faults, f"answered after {took:.2f} s, then FAULT: {faults[0]}"
