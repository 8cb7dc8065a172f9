"""Read chosen topics of a bag (rosbag2 directory, ``.mcap`` or ``.db3``) into topic tables.

rosbags' `Reader` opens the bag and tells its connections, counts and duration; the
messages come by one of two paths:

1. An MCAP storage that is not compressed as a whole file or per message: its chunks,
   located through the file's summary, are walked by `mcap_chunks.chunk_messages` and
   handed over as row blocks (`TopicAccumulator.add_block`).
2. Any other storage (sqlite3, compressed bags), or an MCAP file the walk refuses (no
   chunk index, a malformed chunk, counts that disagree with its statistics): rosbags'
   `Reader.messages`, message by message.

Invariants:

* Both paths decode the same messages into the same tables: arrival order is restored
  per topic by a stable sort on the receive timestamp (`topic_table`), whatever order
  a path read in. When the chunk walk fails part-way, the general path starts again
  from scratch; the two are never merged.
* Only the topics asked for, with the type asked for, are read; the counts and types of
  every topic of the bag are reported in `BagInfo` all the same.
* Format and I/O errors surface as `AnalysisError` naming the bag.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Final

import apsw
import yaml
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from exo_control.analysis.mcap_chunks import ChunkError, chunk_messages, read_index
from exo_control.analysis.msg_types import exo_typestore, store_for_connection
from exo_control.analysis.series import BagInfo
from exo_control.analysis.topic_table import CHUNK_MESSAGES, TopicAccumulator, TopicTable
from exo_control.errors import AnalysisError

#: Called with (messages read, messages expected) while reading.
ProgressCallback = Callable[[int, int], None]

_PROGRESS_EVERY: Final = 16_384
_METADATA: Final = "metadata.yaml"


@dataclass(frozen=True)
class BagContents:
    """Tables read from a bag plus its metadata."""

    info: BagInfo
    tables: dict[str, TopicTable]


def read_topics(
    path: Path | str,
    topics: Mapping[str, str],
    *,
    store: Typestore | None = None,
    progress: ProgressCallback | None = None,
) -> BagContents:
    """Read the chosen topics of a bag into `TopicTable` columns.

    Args:
        path: Bag directory, ``.mcap`` or ``.db3`` file.
        topics: Topic name to the expected message type; topics absent from the bag, or
            of another type, are left out of the result (their reason in ``info``).
        store: Typestore with exo_msgs; by default `exo_typestore`, falling back on the
            definitions stored in the bag.
        progress: Called with (read, expected) every few thousand messages.

    Returns:
        Metadata and one table per topic that was read.

    Raises:
        AnalysisError: The bag is missing or unreadable.
    """
    bag = _resolve_bag_path(Path(path))
    if store is None:
        try:
            store = exo_typestore()
        except AnalysisError:
            store = get_typestore(Stores.ROS2_JAZZY)
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # any failure to open means "unreadable"
        msg = f"cannot read bag {bag}: {exc}"
        raise AnalysisError(msg) from None
    try:
        return _read_open(reader, bag, topics, store, progress)
    except (ReaderError, SerdeError, OSError, apsw.Error, ChunkError) as exc:
        msg = f"cannot read bag {bag}: {exc}"
        raise AnalysisError(msg) from None
    finally:
        reader.close()


def _resolve_bag_path(path: Path) -> Path:
    """Accept a bag directory, a storage file, or a directory with one storage file."""
    if not path.exists():
        msg = f"bag not found: {path}"
        raise AnalysisError(msg)
    if path.is_dir() and not (path / _METADATA).exists():
        files = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
        if len(files) == 1:
            return files[0]
        msg = f"{path} is not a rosbag2 directory (no metadata.yaml)"
        raise AnalysisError(msg)
    return path


def _storage(bag: Path) -> tuple[str, tuple[Path, ...]]:
    """The storage name of an opened bag and its MCAP files that can be read directly.

    The files are those of ``relative_file_paths`` (rosbag2's metadata.yaml), none for a
    sqlite3 bag or one compressed per file or per message.
    """
    if bag.is_file():
        return ("mcap", (bag,)) if bag.suffix == ".mcap" else ("sqlite3", ())
    try:
        info = yaml.safe_load((bag / _METADATA).read_text())["rosbag2_bagfile_information"]
        name = str(info["storage_identifier"])
        mode = str(info.get("compression_mode") or "").lower()
        files = tuple(bag / PurePath(str(p)).name for p in info["relative_file_paths"])
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return "unknown", ()
    return name, files if name == "mcap" and mode in ("", "none") else ()


def _read_open(
    reader: Reader,
    bag: Path,
    topics: Mapping[str, str],
    store: Typestore,
    progress: ProgressCallback | None,
) -> BagContents:
    counts = {t: info.msgcount for t, info in reader.topics.items()}
    types = {t: info.msgtype or "" for t, info in reader.topics.items()}
    conns: list[Connection] = []
    stores: dict[str, tuple[str, Typestore]] = {}
    for topic, msgtype in topics.items():
        found = [c for c in reader.connections if c.topic == topic and c.msgtype == msgtype]
        if not found:
            continue
        stores[topic] = (msgtype, store_for_connection(store, found[0]))
        conns.extend(found)
    total = sum(c.msgcount for c in conns)
    wanted = {topic: msgtype for topic, (msgtype, _) in stores.items()}

    def fresh() -> dict[str, TopicAccumulator]:
        return {t: TopicAccumulator(t, mt, st) for t, (mt, st) in stores.items()}

    storage, files = _storage(bag)
    accs = fresh()
    done = -1
    if conns and files:
        try:
            done = _read_chunks(files, wanted, accs, total, progress)
        except ChunkError:
            accs = fresh()
    if done < 0:
        done = _read_messages(reader, conns, accs, total, progress) if conns else 0
    if progress is not None:
        progress(done, max(total, done))
    tables = {topic: acc.table() for topic, acc in accs.items()}
    duration_s = reader.duration * 1e-9 if reader.message_count else 0.0
    info = BagInfo(
        path=str(bag),
        storage=storage,
        duration_s=float(duration_s),
        message_counts=counts,
        topic_types=types,
        dropped_messages={t: tab.dropped for t, tab in tables.items() if tab.dropped},
    )
    return BagContents(info, tables)


def _read_chunks(
    files: Sequence[Path],
    wanted: Mapping[str, str],
    accs: Mapping[str, TopicAccumulator],
    total: int,
    progress: ProgressCallback | None,
) -> int:
    """Path 1: the MCAP files chunk by chunk; return the number of messages."""
    done = 0
    for path in files:
        with path.open("rb") as bio:
            index = read_index(bio)
            for block in chunk_messages(bio, index, wanted):
                accs[block.topic].add_block(block.rows, block.log_time_ns)
                done += block.rows.shape[0]
                if progress is not None:
                    progress(done, total)
    return done


def _read_messages(
    reader: Reader,
    conns: Sequence[Connection],
    accs: Mapping[str, TopicAccumulator],
    total: int,
    progress: ProgressCallback | None,
) -> int:
    """Path 2: rosbags' message iterator; return the number of messages."""
    done = 0
    sinks = {c.id: (accs[c.topic].raws.append, accs[c.topic].stamps.append) for c in conns}
    for conn, stamp, data in reader.messages(connections=conns):
        add_raw, add_stamp = sinks[conn.id]
        add_raw(data)
        add_stamp(stamp)
        done += 1
        if done % _PROGRESS_EVERY == 0:
            _flush_full(accs)
            if progress is not None:
                progress(done, total)
    return done


def _flush_full(accs: Mapping[str, TopicAccumulator]) -> None:
    """Decode the topics that hold `CHUNK_MESSAGES` raw messages or more."""
    for acc in accs.values():
        if len(acc.raws) >= CHUNK_MESSAGES:
            acc.flush()
