"""Replaying a rosbag2 bag with its original timing (no ROS import).

The replay node (`bag_replay`) is a shell around three pieces:

* `BagSource` opens a bag with rosbags and yields its raw messages `(receive time ns,
  RawMessage)` in time order, for all topics or a chosen set, as often as asked (loop).
* `schedule` turns those timestamps into wall-clock offsets from the start of the
  playback: a message received `dt` after the playback origin (the bag's start plus
  `start_offset_s`) is due `dt / rate` after the playback starts. With `loop` the bag
  is played again, each pass starting where the previous one ended.
* `play` waits for each due time on a monotonic clock (cancellable) and hands the
  message over; it never skips a late message, it reports how late it got.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, NamedTuple, TypeVar

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Reader

from exo_core.errors import ConfigError

T = TypeVar("T")

#: A pass of a looped playback lasts at least this much bag time (a one-message bag
#: would otherwise loop without pause).
MIN_PASS_NS = 1_000_000


class RawMessage(NamedTuple):
    """One message of a bag: topic, type and the CDR bytes as recorded."""

    topic: str
    msgtype: str
    data: bytes


class ReplayTopic(NamedTuple):
    """A topic of the bag that will be replayed."""

    topic: str
    msgtype: str
    offered_qos: tuple[Qos, ...]
    message_count: int


class Scheduled(NamedTuple, Generic[T]):
    """A message with the time it is due.

    Attributes:
        wall_s: seconds after the start of the playback when it is due.
        bag_time_ns: its timestamp in the bag (receive time when it was recorded).
        item: the message.
        pass_index: 0 for the first pass, 1 for the first repetition of a loop, ...
    """

    wall_s: float
    bag_time_ns: int
    item: T
    pass_index: int


def validate_timing(rate: float, start_offset_s: float) -> None:
    """Check the playback rate and offset.

    Raises:
        ConfigError: rate not > 0 and finite, or offset negative or not finite.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ConfigError(f"rate must be a finite factor > 0, not {rate}")
    if not (math.isfinite(start_offset_s) and start_offset_s >= 0):
        raise ConfigError(f"start_offset_s must be >= 0, not {start_offset_s}")


def schedule(
    source: Callable[[], Iterable[tuple[int, T]]],
    *,
    bag_start_ns: int,
    rate: float = 1.0,
    start_offset_s: float = 0.0,
    loop: bool = False,
    max_passes: int | None = None,
) -> Iterator[Scheduled[T]]:
    """When each message of a bag is due, relative to the start of the playback.

    Args:
        source: returns the messages `(timestamp ns, item)` in time order; called once
            per pass.
        bag_start_ns: the bag's start time; `start_offset_s` counts from it.
        rate: playback speed factor (2: twice as fast).
        start_offset_s: skip the messages of the first seconds of the bag.
        loop: repeat the bag until the consumer stops (or `max_passes`).
        max_passes: stop after this many passes (None: no limit).

    Yields:
        The messages at or after the offset with their due time, pass after pass.

    Raises:
        ConfigError: a bad rate or offset.
    """
    validate_timing(rate, start_offset_s)
    origin_ns = bag_start_ns + round(start_offset_s * 1e9)
    base_s = 0.0
    pass_index = 0
    while max_passes is None or pass_index < max_passes:
        last_ns: int | None = None
        for stamp_ns, item in source():
            if stamp_ns < origin_ns:
                continue
            yield Scheduled(
                base_s + (stamp_ns - origin_ns) / 1e9 / rate, stamp_ns, item, pass_index
            )
            last_ns = stamp_ns
        if last_ns is None or not loop:
            return
        base_s += max(last_ns - origin_ns, MIN_PASS_NS) / 1e9 / rate
        pass_index += 1


@dataclass
class PlayStats:
    """How a playback went.

    Attributes:
        published: messages handed over.
        late: messages handed over more than `late_threshold_s` after their due time.
        max_lateness_s: the worst lateness.
        duration_s: wall time from the start to the last message.
        stopped: the playback was cancelled before its end.
    """

    published: int = 0
    late: int = 0
    max_lateness_s: float = 0.0
    duration_s: float = 0.0
    stopped: bool = False


def play(
    items: Iterable[Scheduled[T]],
    emit: Callable[[Scheduled[T]], None],
    *,
    stop: threading.Event | None = None,
    now_s: Callable[[], float] = time.monotonic,
    wait_s: Callable[[float], bool] | None = None,
    late_threshold_s: float = 0.005,
) -> PlayStats:
    """Hand each item to `emit` when it is due.

    Args:
        items: scheduled messages, due times non-decreasing.
        emit: publishes one message.
        stop: set to cancel the playback.
        now_s: monotonic clock, s.
        wait_s: waits up to the given seconds, returns True when cancelled
            (default: `stop.wait`, or `time.sleep` without `stop`).
        late_threshold_s: lateness above which a message counts as late.

    Returns:
        Counts and lateness.
    """
    if wait_s is None:
        if stop is not None:
            wait_s = stop.wait
        else:

            def wait_s(dt: float) -> bool:
                time.sleep(dt)
                return False

    stats = PlayStats()
    start = now_s()
    for entry in items:
        while True:
            if stop is not None and stop.is_set():
                stats.stopped = True
                return stats
            remaining = entry.wall_s - (now_s() - start)
            if remaining <= 0:
                break
            if wait_s(remaining):
                stats.stopped = True
                return stats
        lateness = (now_s() - start) - entry.wall_s
        emit(entry)
        stats.published += 1
        stats.max_lateness_s = max(stats.max_lateness_s, lateness)
        if lateness > late_threshold_s:
            stats.late += 1
        stats.duration_s = now_s() - start
    return stats


class BagSource:
    """A bag opened for replay: its topics and its messages, as often as asked.

    Use as a context manager or call `close`.
    """

    def __init__(self, path: Path | str, topics: Collection[str] = ()) -> None:
        """Open the bag and pick the topics.

        Args:
            path: bag directory (or storage file).
            topics: topics to replay; empty: all.

        Raises:
            ConfigError: the bag cannot be opened, or a topic is not in it.
        """
        self.path = Path(path)
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except Exception as exc:  # rosbags ReaderError, OSError, a torn MCAP file
            hint = ""
            if "magic" in str(exc).lower() or "footer" in str(exc).lower():
                hint = " (a killed recording? run `bag_recover` on it first)"
            raise ConfigError(f"cannot open bag {self.path}: {exc}{hint}") from None
        by_topic: dict[str, list[Connection]] = {}
        for conn in self._reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        missing = sorted(set(topics) - set(by_topic))
        if missing:
            self._reader.close()
            raise ConfigError(f"topics {missing} are not in {self.path}; it has {sorted(by_topic)}")
        chosen = sorted(set(topics)) if topics else sorted(by_topic)
        self.topics: dict[str, ReplayTopic] = {}
        self._connections: list[Connection] = []
        for topic in chosen:
            conns = by_topic[topic]
            self._connections += conns
            qos = tuple(q for c in conns for q in getattr(c.ext, "offered_qos_profiles", ()))
            self.topics[topic] = ReplayTopic(
                topic, conns[0].msgtype, qos, sum(c.msgcount for c in conns)
            )

    @property
    def start_ns(self) -> int:
        """The bag's first timestamp (of any topic)."""
        return int(self._reader.start_time)

    @property
    def end_ns(self) -> int:
        """Just past the bag's last timestamp."""
        return int(self._reader.end_time)

    def messages(self) -> Iterator[tuple[int, RawMessage]]:
        """The chosen topics' messages in time order, as `(timestamp ns, message)`."""
        for conn, stamp_ns, data in self._reader.messages(connections=self._connections):
            yield stamp_ns, RawMessage(conn.topic, conn.msgtype, bytes(data))

    def close(self) -> None:
        """Close the bag."""
        self._reader.close()

    def __enter__(self) -> BagSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
