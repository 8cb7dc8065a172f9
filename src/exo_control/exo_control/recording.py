"""Writing a rosbag2 bag of raw CDR messages with rosbags (no ROS import).

The recorder node hands over the exact bytes rclpy received (`raw=True` subscriptions);
this module owns the bag: one connection per topic with the message definition from the
typestore (exo_msgs registered), per-topic counts, and a size/duration split into
numbered bags `<output>/<name>_<index>/`, each a complete rosbag2 directory.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys.store import Typestore

from exo_control.errors import ConfigError, ExoControlError

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class RecorderError(ExoControlError):
    """The bag could not be opened or written."""


@dataclass(frozen=True)
class RecorderConfig:
    """Validated recorder settings.

    Attributes:
        output: the bag directory (split bags become `<output>_<index>`).
        storage: `mcap` (default) or `sqlite3`.
        max_bag_size_bytes: split when a bag's payload reaches this (0: never).
        max_bag_duration_s: split when a bag spans this much receive time (0: never).
    """

    output: Path
    storage: str = "mcap"
    max_bag_size_bytes: int = 0
    max_bag_duration_s: float = 0.0

    def __post_init__(self) -> None:
        if self.storage not in STORAGES:
            raise ConfigError(f"storage must be one of {sorted(STORAGES)}, not {self.storage!r}")
        if self.max_bag_size_bytes < 0 or self.max_bag_duration_s < 0:
            raise ConfigError("split limits must be >= 0")


@dataclass
class TopicStats:
    """What one topic delivered."""

    msgtype: str
    received: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0


@dataclass
class BagSet:
    """The bag currently written and the ones closed before it (after splits)."""

    config: RecorderConfig
    typestore: Typestore
    clock_ns: Callable[[], int] = time.time_ns
    stats: dict[str, TopicStats] = field(default_factory=dict)
    closed: list[Path] = field(default_factory=list)
    _writer: Writer | None = None
    _path: Path | None = None
    _connections: dict[str, object] = field(default_factory=dict)
    _offered_qos: dict[str, list[object]] = field(default_factory=dict)
    _bag_bytes: int = 0
    _bag_start_ns: int = 0
    _index: int = 0

    @property
    def path(self) -> Path | None:
        """Directory of the bag being written."""
        return self._path

    @property
    def is_open(self) -> bool:
        """True while a bag is being written."""
        return self._writer is not None

    def open(self) -> Path:
        """Open the next bag; the first is `output` itself, later ones `output_<index>`."""
        if self._writer is not None:
            return self._path  # type: ignore[return-value]
        out = self.config.output
        path = out if self._index == 0 else out.with_name(f"{out.name}_{self._index}")
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            writer = Writer(path, version=9, storage_plugin=STORAGES[self.config.storage])
            writer.open()
        except Exception as exc:  # rosbags raises WriterError, OSError
            raise RecorderError(f"cannot open bag {path}: {exc}") from None
        self._writer, self._path = writer, path
        self._connections.clear()
        self._bag_bytes = 0
        self._bag_start_ns = self.clock_ns()
        self._index += 1
        for topic, stats in self.stats.items():
            self._add_connection(topic, stats.msgtype)
        return path

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register a topic (rosbags type name, e.g. `sensor_msgs/msg/JointState`)."""
        if topic in self.stats:
            return
        try:
            self.typestore.hash_rihs01(msgtype)
        except Exception:
            raise RecorderError(f"type {msgtype} of {topic} is not in the typestore") from None
        self.stats[topic] = TopicStats(msgtype)
        if self._writer is not None:
            self._add_connection(topic, msgtype)

    def _add_connection(self, topic: str, msgtype: str) -> None:
        assert self._writer is not None
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore
        )

    def write(self, topic: str, data: bytes, stamp_ns: int | None = None) -> None:
        """Write one serialized message received on `topic`."""
        stats = self.stats[topic]
        now = self.clock_ns() if stamp_ns is None else stamp_ns
        stats.received += 1
        stats.bytes += len(data)
        stats.first_ns = stats.first_ns or now
        stats.last_ns = now
        if self._writer is None:
            return
        self._writer.write(self._connections[topic], now, data)  # type: ignore[arg-type]
        self._bag_bytes += len(data)
        if self._should_split(now):
            self.split()

    def _should_split(self, now_ns: int) -> bool:
        cfg = self.config
        if cfg.max_bag_size_bytes and self._bag_bytes >= cfg.max_bag_size_bytes:
            return True
        return bool(cfg.max_bag_duration_s) and (
            now_ns - self._bag_start_ns >= cfg.max_bag_duration_s * 1e9
        )

    def split(self) -> Path:
        """Close the current bag and open the next one; returns the new bag's path."""
        self.close()
        return self.open()

    def close(self) -> Path | None:
        """Close the current bag (writes its metadata.yaml); returns its path."""
        writer, path = self._writer, self._path
        self._writer = None
        if writer is None:
            return None
        writer.close()
        assert path is not None
        self.closed.append(path)
        return path

    def summary(self) -> str:
        """One line per topic: messages and bytes received."""
        lines = [f"{'topic':<32} {'type':<36} {'messages':>9} {'MB':>8}"]
        for topic, s in sorted(self.stats.items()):
            lines.append(f"{topic:<32} {s.msgtype:<36} {s.received:>9} {s.bytes / 1e6:>8.2f}")
        return "\n".join(lines)
