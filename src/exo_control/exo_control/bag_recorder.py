"""`ros2 run exo_control bag_recorder`: record topics to a rosbag2 bag with rosbags.

Subscribes with `raw=True` to each chosen topic as it appears in the graph (QoS adapted
to its publishers, as rosbag2 does) and writes the serialized bytes it receives,
unchanged, with the message definitions, into an MCAP (default) or sqlite3 bag.

Parameters: output (bag directory, required), topics (empty: every topic), storage,
max_bag_size_mb, max_bag_duration_s, discovery_period_s, start_paused.
Services: /exo/recorder/start, /exo/recorder/stop, /exo/recorder/split (std_srvs/Trigger).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from exo_control.errors import ConfigError
from exo_control.recording import BagSet, RecorderConfig, RecorderError
from exo_control.typestore import exo_typestore


def _ros_to_rosbags_type(ros_type: str) -> str:
    """`sensor_msgs/msg/JointState` is the same name in both worlds."""
    return ros_type


class BagRecorderNode(Node):
    """Records raw messages of the chosen topics."""

    def __init__(self) -> None:
        super().__init__("bag_recorder")
        d = ParameterDescriptor
        self.declare_parameter(
            "output", "", d(description="bag directory to create", read_only=True)
        )
        self.declare_parameter(
            "topics", [""], d(description="topics to record; empty: every topic", read_only=True)
        )
        self.declare_parameter("storage", "mcap", d(description="mcap or sqlite3", read_only=True))
        self.declare_parameter("max_bag_size_mb", 0.0, d(description="split size, MB (0: none)"))
        self.declare_parameter(
            "max_bag_duration_s", 0.0, d(description="split duration, s (0: none)")
        )
        self.declare_parameter(
            "discovery_period_s", 0.2, d(description="topic discovery period, s")
        )
        self.declare_parameter("start_paused", False, d(description="wait for /exo/recorder/start"))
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
                self.bags.add_topic(topic, msgtype)
            except RecorderError as exc:
                self.get_logger().warning(f"not recording {topic}: {exc}", once=True)
                continue
            qos = QoSProfile(depth=1000)
            if all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers):
                qos.reliability = ReliabilityPolicy.RELIABLE
            else:
                qos.reliability = ReliabilityPolicy.BEST_EFFORT
            if all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
            ):
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            msg_class = _message_class(types[0])
            self._subs[topic] = self.create_subscription(
                msg_class, topic, lambda data, t=topic: self.bags.write(t, data), qos, raw=True
            )
            self.get_logger().info(f"recording {topic} ({types[0]})")

    def _on_start(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, f"recording to {self.bags.open()}"
        return res

    def _on_stop(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        path = self.bags.close()
        res.success, res.message = True, f"closed {path}" if path else "was not recording"
        return res

    def _on_split(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.bags.is_open:
            res.success, res.message = False, "not recording"
            return res
        res.success, res.message = True, f"now recording to {self.bags.split()}"
        return res

    def finish(self) -> None:
        """Close the bag and log the per-topic summary."""
        path = self.bags.close()
        self.get_logger().info(f"closed {path}\n{self.bags.summary()}")


def _message_class(ros_type: str) -> Any:
    """Import the Python class of `pkg/msg/Name` (rosidl_runtime_py is not on PyPI)."""
    import importlib

    package, kind, name = ros_type.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def main(args: list[str] | None = None) -> int:
    """Entry point."""
    rclpy.init(args=args)
    # SIGTERM ends the recording as cleanly as Ctrl-C (the bringup escalates to it).
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    node = None
    code = 0
    try:
        node = BagRecorderNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, RecorderError) as exc:
        print(f"bag_recorder: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.finish()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
