"""Writing a rosbag2 bag of raw CDR messages with rosbags (no ROS import).

The recorder node hands over the exact bytes rclpy received (`raw=True` subscriptions);
this module owns the bag: one connection per topic with the message definition from the
typestore (exo_msgs registered) and the publishers' offered QoS, per-topic counts, and a
size/duration split into numbered bags `<output>_<index>/`, each a complete rosbag2
directory.

Kill safety. rosbags' MCAP writer keeps the current chunk (up to 1 MiB of messages, and
the schema and channel records) in memory and writes the summary, footer and
`metadata.yaml` only on close, so a SIGKILL would lose everything since the last chunk
and leave no readable bag. `BagSet.flush` (every `flush_period_s` of receive time)
closes the pending chunk, hands the file's buffer to the kernel (an MCAP file) or
commits (sqlite3) through `flush_storage` (rosbags' writer has no public flush: the one
use of its storage classes), and rewrites a snapshot `metadata.yaml` marked incomplete
(`custom_data: {exo_recorder.complete: 'false'}`). A killed recording thus loses at most
one flush period, and `exo_control.recording.recover.recover_bag` rewrites what reached the
disk as a complete bag.

Continuity. Each message comes with its publisher's sequence number (DDS numbers every
sample a writer sends from 1); `SequenceTrack` keeps, per topic with one publisher, the
first number (a first number above 1: the recording began after the publisher's first
messages) and every jump (messages lost). With those, the middleware's own loss reports
and the publishers' counts, `continuity_problems` says in one line per topic what is
missing; an empty list is a complete recording. For a type whose first field is a
`std_msgs/Header` or a `builtin_interfaces/Time` the spacing of consecutive stamps is
kept too (`StampGaps`): a step larger than `GAP_FACTOR` median periods is a *suspected
drop* (information only: a real-time loop may skip a period without losing a sample).
`BagSet.close` writes the per-topic summary as `recording_summary.yaml` beside
`metadata.yaml`.
"""

from __future__ import annotations

import math
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, NamedTuple, TypeAlias

import yaml
from rosbags.interfaces import Connection, ConnectionExtRosbag2, Nodetype, Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys.store import Typestore

from exo_control.errors import ExoControlError
from exo_core.errors import ConfigError

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
#: File beside metadata.yaml with the per-topic counts and stamp gaps of one bag.
SUMMARY_FILE: Final = "recording_summary.yaml"
METADATA_FILE: Final = "metadata.yaml"
#: metadata.yaml custom_data key: 'false' in the periodic snapshots, 'true' once closed.
COMPLETE_KEY: Final = "exo_recorder.complete"
#: A stamp step larger than this many median periods counts as a suspected drop.
GAP_FACTOR: Final = 1.5
#: Stamp steps are counted in bins of this width (1 us): exact for lockstep streams,
#: bounded memory for jittery wall-clock stamps.
STAMP_BIN_NS: Final = 1_000
#: Gap statistics are reported only for a regular stream: at most this share of steps
#: <= 0, and at least MIN_PERIODIC_FRACTION of the steps within GAP_FACTOR of the median
#: (several publishers on one topic, e.g. /diagnostics, interleave their stamps: there is
#: no period to judge by).
MAX_NON_INCREASING_FRACTION: Final = 0.01
MIN_PERIODIC_FRACTION: Final = 0.9
#: Types whose first field carries the message's stamp at CDR offset 4.
_STAMP_TYPES: Final = frozenset({"std_msgs/msg/Header", "builtin_interfaces/msg/Time"})
_STAMP_LE: Final = struct.Struct("<iI")
_STAMP_BE: Final = struct.Struct(">iI")
#: A serialized message as rclpy or rosbags hands it over.
Buffer: TypeAlias = bytes | memoryview


class RecorderError(ExoControlError):
    """The bag could not be opened, written or recovered."""


@dataclass(frozen=True)
class RecorderConfig:
    """Validated recorder settings.

    Attributes:
        output: the bag directory (split bags become `<output>_<index>`).
        storage: `mcap` (default) or `sqlite3`.
        max_bag_size_bytes: split when a bag's payload reaches this (0: never).
        max_bag_duration_s: split when a bag spans this much receive time (0: never).
        flush_period_s: close the pending chunk / commit and refresh the snapshot
            metadata.yaml this often, in receive time (0: only on close; a killed
            recording then loses up to a 1 MiB chunk).
    """

    output: Path
    storage: str = "mcap"
    max_bag_size_bytes: int = 0
    max_bag_duration_s: float = 0.0
    flush_period_s: float = 1.0

    def __post_init__(self) -> None:
        if self.storage not in STORAGES:
            raise ConfigError(f"storage must be one of {sorted(STORAGES)}, not {self.storage!r}")
        if self.max_bag_size_bytes < 0 or self.max_bag_duration_s < 0:
            raise ConfigError("split limits must be >= 0")
        if not (math.isfinite(self.flush_period_s) and self.flush_period_s >= 0):
            raise ConfigError(f"flush_period_s must be >= 0, not {self.flush_period_s}")


def header_stamp_ns(data: Buffer) -> int | None:
    """The stamp at the start of a CDR message whose first field is a Header or a Time.

    Args:
        data: serialized message (4-byte encapsulation header, then the fields).

    Returns:
        The stamp in ns, or None when the buffer is too short or not plain CDR.
    """
    if len(data) < 12 or data[0] != 0 or data[1] > 1:
        return None
    sec, nanosec = (_STAMP_LE if data[1] == 1 else _STAMP_BE).unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def is_stamped(typestore: Typestore, msgtype: str) -> bool:
    """True when the type's first field is a std_msgs/Header or a builtin_interfaces/Time."""
    fields = typestore.fielddefs[msgtype][1]
    if not fields:
        return False
    kind, detail = fields[0][1]
    return kind == Nodetype.NAME and detail in _STAMP_TYPES


class GapReport(NamedTuple):
    """Spacing of one topic's stamps.

    Attributes:
        stamps: stamps seen.
        median_period_s: median step between consecutive increasing stamps (None: < 2).
        gaps: steps larger than GAP_FACTOR median periods (suspected drops).
        suspected_missing: messages that would fill those gaps at the median period.
        max_step_s: the largest step (None: < 2 stamps).
        non_increasing: steps <= 0 (repeated or out-of-order stamps).
        regular: the stream is regular enough for `gaps` to mean lost messages (few
            non-increasing steps, most steps within GAP_FACTOR of the median).
    """

    stamps: int
    median_period_s: float | None
    gaps: int
    suspected_missing: int
    max_step_s: float | None
    non_increasing: int
    regular: bool


@dataclass
class StampGaps:
    """Histogram of the steps between consecutive stamps of one topic (O(1) per stamp)."""

    bin_ns: int = STAMP_BIN_NS
    stamps: int = 0
    non_increasing: int = 0
    _last_ns: int | None = None
    _steps: Counter[int] = field(default_factory=Counter)

    def add(self, stamp_ns: int) -> None:
        """Account for the next stamp."""
        self.stamps += 1
        last, self._last_ns = self._last_ns, stamp_ns
        if last is None:
            return
        step = stamp_ns - last
        if step <= 0:
            self.non_increasing += 1
        else:
            self._steps[step // self.bin_ns] += 1

    def report(self) -> GapReport:
        """Median period and the steps larger than GAP_FACTOR times it."""
        total = sum(self._steps.values())
        if total == 0:
            return GapReport(self.stamps, None, 0, 0, None, self.non_increasing, False)
        keys = sorted(self._steps)
        seen, median_key = 0, keys[-1]
        for key in keys:
            seen += self._steps[key]
            if 2 * seen >= total:
                median_key = key
                break
        gaps = missing = periodic = 0
        if median_key > 0:
            for key in keys:
                count = self._steps[key]
                if key > GAP_FACTOR * median_key:
                    gaps += count
                    missing += count * max(1, round(key / median_key) - 1)
                elif key * GAP_FACTOR >= median_key:
                    periodic += count
        steps = total + self.non_increasing
        regular = (
            median_key > 0
            and self.non_increasing <= MAX_NON_INCREASING_FRACTION * steps
            and periodic >= MIN_PERIODIC_FRACTION * steps
        )
        return GapReport(
            stamps=self.stamps,
            median_period_s=median_key * self.bin_ns / 1e9,
            gaps=gaps,
            suspected_missing=missing,
            max_step_s=keys[-1] * self.bin_ns / 1e9,
            non_increasing=self.non_increasing,
            regular=regular,
        )


#: Jumps kept by number in a SequenceTrack (the rest are counted only).
MAX_LISTED_GAPS: Final = 20


@dataclass
class SequenceTrack:
    """Continuity of one topic's publication sequence numbers.

    Numbers are per publisher, so they say something only while the topic has one
    publisher: once a second one has matched, the track is `ambiguous` and only counts.
    A number 1 after others is a new publisher (a restarted node), counted in `restarts`.

    Attributes:
        first: the first number seen (None: none yet, or the middleware gives none).
        last: the highest number seen since the publisher's numbering (re)started.
        gaps: jumps (a number more than one above the last).
        missing: messages inside those jumps.
        non_increasing: numbers not above the last (repeats, reordering).
        restarts: numbering that began again at 1.
        unnumbered: messages without a sequence number.
        max_publishers: the most publishers matched at once.
        listed: the first MAX_LISTED_GAPS jumps as (last number before, messages missing).
    """

    first: int | None = None
    last: int | None = None
    gaps: int = 0
    missing: int = 0
    non_increasing: int = 0
    restarts: int = 0
    unnumbered: int = 0
    max_publishers: int = 0
    listed: list[tuple[int, int]] = field(default_factory=list)

    @property
    def ambiguous(self) -> bool:
        """True once several publishers matched: the numbers interleave."""
        return self.max_publishers > 1

    @property
    def start_missing(self) -> int:
        """Messages the publisher sent before the first one recorded (0 if unknown)."""
        if self.first is None or self.ambiguous or self.restarts:
            return 0
        return self.first - 1

    def add(self, seq: int | None, publishers: int = 1) -> None:
        """Account for the next message's sequence number with `publishers` matched."""
        self.max_publishers = max(self.max_publishers, publishers)
        if seq is None or seq <= 0:
            self.unnumbered += 1
            return
        last = self.last
        if last is None:
            self.first = self.last = seq
            return
        if seq == last + 1 or self.ambiguous:
            self.last = seq
        elif seq == 1:
            self.restarts += 1
            self.last = seq
        elif seq <= last:
            self.non_increasing += 1  # `last` stays the highest number seen
        else:
            self.gaps += 1
            self.missing += seq - last - 1
            if len(self.listed) < MAX_LISTED_GAPS:
                self.listed.append((last, seq - last - 1))
            self.last = seq

    def as_dict(self) -> dict[str, Any]:
        """Plain data for the summary file."""
        return {
            "first": self.first,
            "last": self.last,
            "tracked": not self.ambiguous and self.first is not None,
            "max_publishers": self.max_publishers,
            "start_missing": self.start_missing,
            "gaps": self.gaps,
            "missing": self.missing,
            "non_increasing": self.non_increasing,
            "restarts": self.restarts,
            "unnumbered": self.unnumbered,
            "listed_gaps": [{"after": a, "missing": m} for a, m in self.listed],
        }


@dataclass
class TopicStats:
    """What one topic delivered.

    Attributes:
        msgtype: rosbags type name.
        received: messages received (counted while paused too, in the cumulative stats).
        bytes: payload bytes received.
        first_ns: receive time of the first message (ns since the epoch).
        last_ns: receive time of the last message.
        lost: messages the middleware reported lost (subscription message_lost events).
        incompatible: publishers whose QoS kept them from matching (incompatible_qos).
        gaps: stamp spacing, for types with a leading Header/Time (else None).
        sequence: continuity of the publishers' sequence numbers.
    """

    msgtype: str
    received: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0
    lost: int = 0
    incompatible: int = 0
    gaps: StampGaps | None = None
    sequence: SequenceTrack = field(default_factory=SequenceTrack)

    def add(
        self, data: Buffer, receive_ns: int, seq: int | None = None, publishers: int = 1
    ) -> None:
        """Account for one message (`seq`: its publisher's sequence number)."""
        self.received += 1
        self.sequence.add(seq, publishers)
        self.bytes += len(data)
        self.first_ns = self.first_ns or receive_ns
        self.last_ns = receive_ns
        if self.gaps is not None:
            stamp = header_stamp_ns(data)
            if stamp is not None:
                self.gaps.add(stamp)

    def as_dict(self) -> dict[str, Any]:
        """Plain data for the summary file."""
        span_s = (self.last_ns - self.first_ns) / 1e9
        out: dict[str, Any] = {
            "type": self.msgtype,
            "received": self.received,
            "bytes": self.bytes,
            "rate_hz": round((self.received - 1) / span_s, 3) if span_s > 0 else None,
            "lost_reported_by_middleware": self.lost,
            "incompatible_publishers": self.incompatible,
            "sequence": self.sequence.as_dict(),
        }
        if self.gaps is not None:
            rep = self.gaps.report()
            out["stamps"] = {
                "count": rep.stamps,
                "median_period_s": rep.median_period_s,
                "max_step_s": rep.max_step_s,
                "non_increasing": rep.non_increasing,
                "regular": rep.regular,
                "suspected_drops": rep.gaps if rep.regular else None,
                "suspected_missing": rep.suspected_missing if rep.regular else None,
            }
        return out


def new_topic_stats(typestore: Typestore, msgtype: str) -> TopicStats:
    """Empty stats for a topic of `msgtype`, with stamp gaps when the type has a stamp."""
    return TopicStats(msgtype, gaps=StampGaps() if is_stamped(typestore, msgtype) else None)


def summary_table(stats: Mapping[str, TopicStats]) -> str:
    """One line per topic: messages, MB, first sequence number, missing, lost, stamp gaps."""
    lines = [
        f"{'topic':<32} {'type':<36} {'messages':>9} {'MB':>8} {'first#':>7} "
        f"{'missing':>7} {'lost':>6} {'stamp gaps':>10}"
    ]
    for topic, s in sorted(stats.items()):
        gaps = "-"
        if s.gaps is not None:
            rep = s.gaps.report()
            gaps = str(rep.gaps) if rep.regular else "n/a"
        seq = s.sequence
        first = "n/a" if seq.ambiguous or seq.first is None else str(seq.first)
        missing = "n/a" if seq.ambiguous else str(seq.missing)
        lines.append(
            f"{topic:<32} {s.msgtype:<36} {s.received:>9} {s.bytes / 1e6:>8.2f} "
            f"{first:>7} {missing:>7} {s.lost:>6} {gaps:>10}"
        )
    return "\n".join(lines)


def continuity_problems(
    stats: Mapping[str, TopicStats], *, require_start: bool = True
) -> list[str]:
    """What a recording lacks, one line per topic and kind (empty: complete).

    Args:
        stats: per-topic counts of the recording.
        require_start: a topic whose first recorded message is not its publisher's
            first is a problem too (the bringup's start gate promises that).
    """
    problems = []
    for topic, s in sorted(stats.items()):
        seq = s.sequence
        if seq.missing:
            where = ", ".join(f"{m} after #{a}" for a, m in seq.listed[:3])
            more = f" (+{seq.gaps - 3} more gaps)" if seq.gaps > 3 else ""
            problems.append(
                f"{topic}: {seq.missing} messages missing in {seq.gaps} gap(s): {where}{more}"
            )
        if s.lost:
            problems.append(f"{topic}: {s.lost} messages reported lost by the middleware")
        if s.incompatible:
            problems.append(
                f"{topic}: {s.incompatible} publisher(s) with incompatible QoS not recorded"
            )
        if require_start and seq.start_missing:
            problems.append(
                f"{topic}: recording began after its publisher's first "
                f"{seq.start_missing} message(s)"
            )
    return problems


def count_problems(
    received: Mapping[str, int], published: Mapping[str, int], *, exact: Iterable[str] = ()
) -> list[str]:
    """Compare what the recorder received with what the publishers say they published.

    Args:
        received: messages received per topic.
        published: messages published per topic (summed over its publishers).
        exact: topics whose publishers were quiet when `published` was taken, so the
            counts must be equal; on the others the recorder may have received more.
    """
    exact = set(exact)
    problems = []
    for topic, count in sorted(published.items()):
        got = received.get(topic, 0)
        if got < count or (topic in exact and got != count):
            problems.append(f"{topic}: {got} messages recorded, its publishers sent {count}")
    return problems


def summary_dict(
    stats: Mapping[str, TopicStats], *, bag: Path | None, storage: str, complete: bool
) -> dict[str, Any]:
    """The content of recording_summary.yaml."""
    topics = {topic: s.as_dict() for topic, s in sorted(stats.items())}
    suspected = [t["stamps"]["suspected_missing"] for t in topics.values() if "stamps" in t]
    problems = continuity_problems(stats, require_start=False)
    late = [
        f"{topic}: began after its publisher's first {s.sequence.start_missing} message(s)"
        for topic, s in sorted(stats.items())
        if s.sequence.start_missing
    ]
    return {
        "bag": str(bag) if bag is not None else None,
        "storage": storage,
        "complete": complete,
        "gap_factor": GAP_FACTOR,
        "messages": sum(s.received for s in stats.values()),
        "suspected_missing": sum(x for x in suspected if x is not None),
        "lost_reported_by_middleware": sum(s.lost for s in stats.values()),
        "continuous": not problems,
        "problems": problems,
        "from_first_sample": not late,
        "late_start": late,
        "topics": topics,
    }


def write_summary(path: Path, summary: Mapping[str, Any]) -> Path:
    """Write `summary` as `path/recording_summary.yaml` (atomically); return the file."""
    target = path / SUMMARY_FILE
    tmp = target.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(dict(summary), sort_keys=False))
    tmp.replace(target)
    return target


def metadata_snapshot(writer: Writer, *, complete: bool) -> dict[str, Any]:
    """A rosbag2 metadata.yaml (version 9) for what `writer` has written so far."""
    assert writer.storage is not None
    count = sum(writer.counts.values())
    start = writer.min_timestamp if count else 0
    duration = max(0, writer.max_timestamp - writer.min_timestamp) if count else 0
    name = writer.storage.path.name
    return {
        "rosbag2_bagfile_information": {
            "version": writer.version,
            "storage_identifier": writer.storage_plugin.name.lower(),
            "relative_file_paths": [name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": c.topic,
                        "type": c.msgtype,
                        "serialization_format": c.ext.serialization_format,
                        "offered_qos_profiles": dump_qos_v9(c.ext.offered_qos_profiles),
                        "type_description_hash": c.digest,
                    },
                    "message_count": writer.counts[c.id],
                }
                for c in writer.connections
                if isinstance(c.ext, ConnectionExtRosbag2)
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": {COMPLETE_KEY: "true" if complete else "false"},
            "ros_distro": "rosbags",
        }
    }


def flush_storage(writer: Writer) -> None:
    """Push what `writer` holds in memory to the operating system.

    After this a SIGKILL loses nothing written before. rosbags' `Writer` has no public
    flush (0.11.9, pinned in ros_ws/constraints.txt), so this is the one place that uses
    its storage classes directly; the kill-and-recover tests of test/unit/test_recording.py
    hold it to its promise:

    * MCAP (`McapWriter`): `close_chunk()` writes the pending chunk when it holds a
      message (schema and channel records wait in it for the first one), then `bio.flush()`
      hands the file object's buffer to the kernel.
    * sqlite3 (`Sqlite3Writer`): `conn.commit()`.

    Raises:
        RecorderError: the storage is of neither class (another rosbags version, or a
            closed writer): such a bag would not be kill-safe.
    """
    storage = writer.storage
    if isinstance(storage, McapWriter):
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()
    else:
        raise RecorderError(f"cannot flush a rosbags storage of type {type(storage).__name__}")


def _write_metadata(path: Path, metadata: Mapping[str, Any]) -> None:
    target = path / METADATA_FILE
    tmp = target.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(dict(metadata), sort_keys=False))
    tmp.replace(target)


@dataclass
class BagSet:
    """The bag currently written and the ones closed before it (after splits).

    Attributes:
        stats: per topic, everything received since the recorder started (paused too).
        bag_stats: per topic, what the open bag (or the last closed one) holds.
        closed: the bags closed so far, in order.
        flushes: flushes done so far.
        last_summary: the summary of the last closed bag (recording_summary.yaml).
        notes: more entries for recording_summary.yaml (the recorder's intake figures).
    """

    config: RecorderConfig
    typestore: Typestore
    clock_ns: Callable[[], int] = time.time_ns
    stats: dict[str, TopicStats] = field(default_factory=dict)
    bag_stats: dict[str, TopicStats] = field(default_factory=dict)
    closed: list[Path] = field(default_factory=list)
    flushes: int = 0
    last_summary: dict[str, Any] | None = None
    notes: dict[str, Any] = field(default_factory=dict)
    _writer: Writer | None = None
    _path: Path | None = None
    _connections: dict[str, Connection] = field(default_factory=dict)
    _offered_qos: dict[str, tuple[Qos, ...]] = field(default_factory=dict)
    _bag_bytes: int = 0
    _bag_start_ns: int = 0
    _last_flush_ns: int = 0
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
        """Open the next bag; the first is `output` itself, later ones `output_<index>`.

        Raises:
            RecorderError: the directory exists or cannot be created.
        """
        if self._writer is not None:
            assert self._path is not None
            return self._path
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
        self.bag_stats = {}
        self._bag_bytes = 0
        self._bag_start_ns = self._last_flush_ns = self.clock_ns()
        self._index += 1
        for topic, stats in self.stats.items():
            self._add_connection(topic, stats.msgtype)
        try:
            flush_storage(writer)  # the MCAP header reaches the disk at once
        except RecorderError:
            self._writer = None
            writer.abort()
            raise
        _write_metadata(path, metadata_snapshot(writer, complete=False))
        return path

    def add_topic(self, topic: str, msgtype: str, offered_qos: Iterable[Qos] = ()) -> None:
        """Register a topic (rosbags type name, e.g. `sensor_msgs/msg/JointState`).

        Args:
            topic: topic name.
            msgtype: rosbags type name.
            offered_qos: the publishers' QoS profiles, stored with the connection.

        Raises:
            RecorderError: the type is not in the typestore.
        """
        if topic in self.stats:
            return
        try:
            self.typestore.hash_rihs01(msgtype)
        except Exception:
            raise RecorderError(f"type {msgtype} of {topic} is not in the typestore") from None
        self.stats[topic] = new_topic_stats(self.typestore, msgtype)
        self._offered_qos[topic] = tuple(offered_qos)
        if self._writer is not None:
            self._add_connection(topic, msgtype)

    def _add_connection(self, topic: str, msgtype: str) -> None:
        assert self._writer is not None
        self._connections[topic] = self._writer.add_connection(
            topic,
            msgtype,
            typestore=self.typestore,
            offered_qos_profiles=self._offered_qos.get(topic, ()),
        )
        self.bag_stats[topic] = new_topic_stats(self.typestore, msgtype)

    def note_lost(self, topic: str, count: int) -> None:
        """Add `count` messages the middleware reported lost on `topic`."""
        if topic in self.stats:
            self.stats[topic].lost += count
        if topic in self.bag_stats:
            self.bag_stats[topic].lost += count

    def note_incompatible(self, topic: str, count: int) -> None:
        """Add `count` publishers on `topic` whose QoS kept them from matching."""
        if topic in self.stats:
            self.stats[topic].incompatible += count
        if topic in self.bag_stats:
            self.bag_stats[topic].incompatible += count

    def write(
        self,
        topic: str,
        data: bytes,
        stamp_ns: int | None = None,
        seq: int | None = None,
        publishers: int = 1,
    ) -> None:
        """Write one serialized message received on `topic`.

        Args:
            topic: a topic registered with `add_topic`.
            data: the CDR bytes as received.
            stamp_ns: receive time (default: `clock_ns()`).
            seq: the publisher's sequence number of the message (None: unknown).
            publishers: publishers matched on the topic when it arrived.
        """
        now = self.clock_ns() if stamp_ns is None else stamp_ns
        self.stats[topic].add(data, now, seq, publishers)
        if self._writer is None:
            return
        self._writer.write(self._connections[topic], now, data)
        self.bag_stats[topic].add(data, now, seq, publishers)
        self._bag_bytes += len(data)
        if self._should_split(now):
            self.split()
        else:
            self.flush_if_due(now)

    def _should_split(self, now_ns: int) -> bool:
        cfg = self.config
        if cfg.max_bag_size_bytes and self._bag_bytes >= cfg.max_bag_size_bytes:
            return True
        return bool(cfg.max_bag_duration_s) and (
            now_ns - self._bag_start_ns >= cfg.max_bag_duration_s * 1e9
        )

    def flush_if_due(self, now_ns: int | None = None) -> bool:
        """Flush when `flush_period_s` has passed since the last flush; True if it did."""
        period = self.config.flush_period_s
        if self._writer is None or period <= 0:
            return False
        now = self.clock_ns() if now_ns is None else now_ns
        if now - self._last_flush_ns < period * 1e9:
            return False
        self.flush(now)
        return True

    def flush(self, now_ns: int | None = None) -> None:
        """Hand everything written so far to the OS and refresh the snapshot metadata.yaml."""
        writer, path = self._writer, self._path
        if writer is None or path is None:
            return
        self._last_flush_ns = self.clock_ns() if now_ns is None else now_ns
        try:
            flush_storage(writer)
            _write_metadata(path, metadata_snapshot(writer, complete=False))
        except OSError as exc:
            raise RecorderError(f"cannot flush bag {path}: {exc}") from None
        self.flushes += 1

    def split(self) -> Path:
        """Close the current bag and open the next one; returns the new bag's path."""
        self.close()
        return self.open()

    def close(self) -> Path | None:
        """Close the current bag (metadata.yaml, recording_summary.yaml); return its path."""
        writer, path = self._writer, self._path
        self._writer = None
        if writer is None or path is None:
            return None
        writer.set_custom_data(COMPLETE_KEY, "true")
        writer.close()
        self.last_summary = summary_dict(
            self.bag_stats, bag=path, storage=self.config.storage, complete=True
        )
        self.last_summary.update(self.notes)
        write_summary(path, self.last_summary)
        self.closed.append(path)
        return path

    def summary(self) -> str:
        """One line per topic, over the whole recording: messages, MB, gaps, lost."""
        return summary_table(self.stats)

    def bag_summary(self) -> str:
        """One line per topic of the open (or last closed) bag."""
        return summary_table(self.bag_stats)
