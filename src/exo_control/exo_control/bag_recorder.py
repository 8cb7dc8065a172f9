"""`ros2 run exo_control bag_recorder`: record topics to a rosbag2 bag with rosbags.

Subscribes with `raw=True` to each chosen topic as it appears in the graph (QoS adapted
to its publishers, as rosbag2 does) and writes the serialized bytes it receives,
unchanged, with the message definitions and the publishers' offered QoS, into an MCAP
(default) or sqlite3 bag (`exo_control.recording.BagSet`).

Every `flush_period_s` the pending data is handed to the OS and a snapshot metadata.yaml
is written, so a SIGKILL loses at most that much; `bag_recover` makes such a bag whole.
On stop (service, SIGINT, SIGTERM) the bag is closed, and the per-topic summary (received,
stamp gaps = suspected drops, middleware-reported losses) is logged and written as
`recording_summary.yaml` beside metadata.yaml.

Parameters: output (bag directory, required), topics (empty: every topic), storage,
max_bag_size_mb, max_bag_duration_s, flush_period_s, discovery_period_s, start_paused,
subscription_depth, executor (single or events: the EventsExecutor, spun with spin_once,
takes about half the CPU per message, bench/recorder_throughput.py).
Services: /exo/recorder/start, /exo/recorder/stop, /exo/recorder/split (std_srvs/Trigger).
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from std_srvs.srv import Trigger

from exo_control.errors import ConfigError
from exo_control.recording import BagSet, RecorderConfig, RecorderError
from exo_control.ros_util import describe
from exo_control.typestore import exo_typestore

#: Depth of each raw subscription: one second of a 1 kHz topic.
SUBSCRIPTION_DEPTH = 1000
#: How often the spin loop looks at the stop flag when no message arrives, s.
STOP_POLL_S = 0.1
#: Executors the `executor` parameter may name.
EXECUTORS = ("single", "events")


def _make_executor(name: str) -> Any:
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def _ros_to_rosbags_type(ros_type: str) -> str:
    """`sensor_msgs/msg/JointState` is the same name in both worlds."""
    return ros_type


def _qos_time(duration: Duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def _enum(kind: Any, value: Any) -> Any:
    try:
        return kind(int(value))
    except ValueError:
        return kind.UNKNOWN


def to_bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS as rosbags stores it in the bag (offered_qos_profiles)."""
    return Qos(
        history=_enum(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=_enum(QosReliability, profile.reliability),
        durability=_enum(QosDurability, profile.durability),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=_enum(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class BagRecorderNode(Node):
    """Records raw messages of the chosen topics."""

    def __init__(self) -> None:
        super().__init__("bag_recorder")
        self.declare_parameter(
            "output", "", describe("bag directory to create (required)", read_only=True)
        )
        self.declare_parameter(
            "topics", [""], describe("topics to record; empty: every topic", read_only=True)
        )
        self.declare_parameter("storage", "mcap", describe("mcap or sqlite3", read_only=True))
        self.declare_parameter(
            "max_bag_size_mb",
            0.0,
            describe("split size, MB (0: none)", read_only=True, float_range=(0.0, 1e6)),
        )
        self.declare_parameter(
            "max_bag_duration_s",
            0.0,
            describe("split duration, s (0: none)", read_only=True, float_range=(0.0, 1e6)),
        )
        self.declare_parameter(
            "flush_period_s",
            1.0,
            describe(
                "hand the bag to the OS and refresh metadata.yaml this often, s (0: only on "
                "close); a SIGKILL loses at most this much",
                read_only=True,
                float_range=(0.0, 3600.0),
            ),
        )
        self.declare_parameter(
            "discovery_period_s",
            0.2,
            describe("topic discovery period, s", read_only=True, float_range=(0.01, 60.0)),
        )
        self.declare_parameter(
            "start_paused", False, describe("wait for /exo/recorder/start", read_only=True)
        )
        self.declare_parameter(
            "subscription_depth",
            SUBSCRIPTION_DEPTH,
            describe(
                "history depth of each subscription: messages buffered while the recorder is busy",
                read_only=True,
                int_range=(1, 1_000_000),
            ),
        )
        self.declare_parameter(
            "executor",
            "single",
            describe(
                "rclpy executor: single (SingleThreadedExecutor) or events "
                "(rclpy.experimental.EventsExecutor, less CPU per message)",
                read_only=True,
            ),
        )
        self.executor_name = str(self.get_parameter("executor").value)
        if self.executor_name not in EXECUTORS:
            raise ConfigError(
                f"executor must be one of {sorted(EXECUTORS)}, not {self.executor_name!r}"
            )
        self._depth = int(self.get_parameter("subscription_depth").value)
        output = str(self.get_parameter("output").value)
        if not output:
            raise ConfigError("parameter 'output' (the bag directory) is required")
        topics = [t for t in self.get_parameter("topics").value if t]
        self._wanted = set(topics)
        config = RecorderConfig(
            output=Path(output),
            storage=str(self.get_parameter("storage").value),
            max_bag_size_bytes=int(float(self.get_parameter("max_bag_size_mb").value) * 1e6),
            max_bag_duration_s=float(self.get_parameter("max_bag_duration_s").value),
            flush_period_s=float(self.get_parameter("flush_period_s").value),
        )
        self.bags = BagSet(config, exo_typestore())
        self._subs: dict[str, Any] = {}
        if not bool(self.get_parameter("start_paused").value):
            self.get_logger().info(f"recording to {self.bags.open()}")
        self.create_service(Trigger, "/exo/recorder/start", self._on_start)
        self.create_service(Trigger, "/exo/recorder/stop", self._on_stop)
        self.create_service(Trigger, "/exo/recorder/split", self._on_split)
        period = float(self.get_parameter("discovery_period_s").value)
        self.create_timer(period, self._discover)
        if config.flush_period_s > 0:
            # Writes flush when due; this catches a topic that went quiet.
            self.create_timer(config.flush_period_s, self.bags.flush_if_due)
        self._discover()

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or (self._wanted and topic not in self._wanted):
                continue
            if topic.startswith("/exo/recorder") or len(types) != 1:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            msgtype = _ros_to_rosbags_type(types[0])
            try:
                self.bags.add_topic(topic, msgtype, [to_bag_qos(p.qos_profile) for p in publishers])
            except RecorderError as exc:
                self.get_logger().warning(f"not recording {topic}: {exc}", once=True)
                continue
            qos = QoSProfile(depth=self._depth)
            if all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers):
                qos.reliability = ReliabilityPolicy.RELIABLE
            else:
                qos.reliability = ReliabilityPolicy.BEST_EFFORT
            if all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
            ):
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            msg_class = _message_class(types[0])
            events = SubscriptionEventCallbacks(
                message_lost=lambda status, t=topic: self.bags.note_lost(
                    t, int(status.total_count_change)
                )
            )
            self._subs[topic] = self.create_subscription(
                msg_class,
                topic,
                lambda data, t=topic: self.bags.write(t, data),
                qos,
                raw=True,
                event_callbacks=events,
            )
            self.get_logger().info(f"recording {topic} ({types[0]})")

    def _on_start(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, f"recording to {self.bags.open()}"
        return res

    def _on_stop(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        path = self.bags.close()
        if path is not None:
            self.get_logger().info(f"closed {path}\n{self.bags.bag_summary()}")
        res.success, res.message = True, f"closed {path}" if path else "was not recording"
        return res

    def _on_split(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.bags.is_open:
            res.success, res.message = False, "not recording"
            return res
        res.success, res.message = True, f"now recording to {self.bags.split()}"
        return res

    def finish(self) -> None:
        """Close the bag and log the per-topic summary of the whole recording."""
        path = self.bags.close()
        closed = f"closed {path}" if path is not None else "no bag open"
        self.get_logger().info(f"{closed}; received since start:\n{self.bags.summary()}")


def _message_class(ros_type: str) -> Any:
    """Import the Python class of `pkg/msg/Name` (rosidl_runtime_py is not on PyPI)."""
    import importlib

    package, kind, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def main(args: list[str] | None = None) -> int:
    """Entry point.

    SIGINT and SIGTERM only set a flag that the spin loop checks between callbacks, so a
    stop never interrupts a message half-written into the bag's chunk; the bag is then
    closed with its footer, metadata.yaml and recording_summary.yaml.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    code = 0
    try:
        node = BagRecorderNode()
        executor = _make_executor(node.executor_name)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, RecorderError, InvalidParameterValueException) as exc:
        print(f"bag_recorder: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            try:
                node.finish()
            except (RecorderError, OSError) as exc:
                print(f"bag_recorder: error closing the bag: {exc}", file=sys.stderr)
                code = 2
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
