"""Recover a rosbag2 bag whose recording was killed (no ROS import).

`ros2 run exo_control bag_recover BAG [BAG ...]` (or `recover_bag(path)`) reads what a
killed recorder left on disk and writes a complete bag beside it, `<BAG>_recovered/`,
with the same topics, types, message definitions, offered QoS, raw CDR bytes and
receive timestamps, plus a `recording_summary.yaml` marked `complete: false`.

* MCAP: the file is read record by record from the header with the `mcap` library's
  `StreamReader` (CRCs checked): schema, channel and message records at the top level or
  inside complete chunks (decompressed and checked against their declared size and CRC
  by `exo_control.analysis.mcap_chunks.chunk_data`). The scan stops at the data-end
  record or footer of a file that was closed, or at the first record that runs past the
  end of the file or does not parse (the torn tail of a killed write, or pages of zeros
  allocated but never written); everything before it is kept. A chunk counts whole or
  not at all. The type hash of each channel is recomputed from its embedded message
  definition.
* sqlite3: the committed rows of the `topics`, `message_definitions` and `messages`
  tables (sqlite rolls an interrupted transaction back when it opens the file).

`needs_recovery(path)` tells whether rosbags can open the bag as it is.
"""

from __future__ import annotations

import argparse
import io
import shutil
import sqlite3
import struct
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, BinaryIO, Final, NamedTuple, cast

import yaml
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
from mcap.records import McapRecord as _Record
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_control.analysis.mcap_chunks import ChunkError, chunk_data
from exo_control.recording.recorder import (
    COMPLETE_KEY,
    METADATA_FILE,
    RecorderError,
    TopicStats,
    new_topic_stats,
    summary_dict,
    write_summary,
)

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
#: Suffix of the directory `recover_bag` writes beside the damaged bag.
RECOVERED_SUFFIX: Final = "_recovered"


class McapSchema(NamedTuple):
    """An MCAP schema record: a message type and its definition."""

    id: int
    name: str
    encoding: str
    data: str


class McapChannel(NamedTuple):
    """An MCAP channel record: a topic of a schema."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class McapMessage(NamedTuple):
    """An MCAP message record."""

    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


McapRecord = McapSchema | McapChannel | McapMessage


class _TornError(Exception):
    """A read that runs past the end of its buffer: the record there is torn."""


#: What a torn or corrupt record makes the mcap library (or the chunk check) raise.
_TORN: Final = (_TornError, McapError, ChunkError, struct.error, ValueError)


class _WholeReads(io.BufferedIOBase):
    """A binary file whose reads return all the bytes asked for, or raise `_TornError`.

    `StreamReader` reads what is left of a record at the end of its input and fails only
    later, if at all (on the record's padding); through this wrapper the short read
    itself fails, so a record that runs past the end is torn where it starts, whatever
    its type, and the end of a chunk's records is told from a record cut by it.
    """

    def __init__(self, raw: BinaryIO) -> None:
        super().__init__()
        self._raw = raw

    def readable(self) -> bool:
        return True

    def read(self, size: int | None = -1, /) -> bytes:
        data = self._raw.read(-1 if size is None else size)
        if size is not None and size >= 0 and len(data) < size:
            raise _TornError(f"{size} bytes needed, {len(data)} left")
        return data

    def tell(self) -> int:
        return self._raw.tell()

    @classmethod
    def of(cls, raw: BinaryIO) -> IO[bytes]:
        """Wrap `raw` for `StreamReader` (which needs nothing of it but `read`)."""
        return cast("IO[bytes]", cls(raw))


@dataclass
class McapScan:
    """What a scan of one MCAP file found (filled in while `records()` is iterated).

    Attributes:
        path: the file.
        size_bytes: its size.
        valid_end: offset just past the last record that was read whole.
        chunks: complete chunks read.
        closed: the data section ended with a data-end record or a footer (the writer
            closed the file); False means the tail was torn or missing.
        stop_reason: why the scan stopped.
    """

    path: Path
    size_bytes: int = 0
    valid_end: int = 0
    chunks: int = 0
    closed: bool = False
    stop_reason: str = ""
    schemas: dict[int, McapSchema] = field(default_factory=dict)
    channels: dict[int, McapChannel] = field(default_factory=dict)

    @property
    def torn_bytes(self) -> int:
        """Bytes after the last whole record (0 for a file that was closed)."""
        return 0 if self.closed else self.size_bytes - self.valid_end

    def records(self) -> Iterator[McapRecord]:
        """Schemas, channels and messages in file order, up to the torn tail.

        Raises:
            RecorderError: the file is not an MCAP file of the ros2 profile.
        """
        with self.path.open("rb") as bio:
            bio.seek(0, 2)
            self.size_bytes = bio.tell()
            bio.seek(0)
            stream = StreamReader(_WholeReads.of(bio), emit_chunks=True, validate_crcs=True).records
            self._read_header(stream)
            self.valid_end = bio.tell()
            yield from self._scan_top_level(stream, bio)

    def _read_header(self, stream: Iterator[_Record]) -> None:
        try:
            header = next(stream, None)
        except InvalidMagic:
            raise RecorderError(f"{self.path} is not an MCAP file (bad magic)") from None
        except _TORN:
            header = None
        if self.size_bytes < len(MCAP_MAGIC):
            raise RecorderError(f"{self.path} is not an MCAP file (bad magic)")
        if not isinstance(header, Header):
            raise RecorderError(f"{self.path}: MCAP header record missing or torn")
        if header.profile != "ros2":
            raise RecorderError(f"{self.path}: MCAP profile {header.profile!r} is not ros2")

    def _scan_top_level(self, stream: Iterator[_Record], bio: BinaryIO) -> Iterator[McapRecord]:
        while True:
            start = bio.tell()
            if start == self.size_bytes:
                self.stop_reason = "end of file without footer"
                return
            try:
                record = next(stream, None)
                if record is None or isinstance(record, DataEnd | Footer):
                    self.closed = True
                    self.valid_end = bio.tell()
                    self.stop_reason = "data end" if isinstance(record, DataEnd) else "footer"
                    return
                if isinstance(record, Chunk):
                    inner = self._chunk_records(record)
                else:
                    parsed = self._parse(record)
                    inner = [parsed] if parsed is not None else []
            except _TORN as exc:
                self.stop_reason = f"torn record at offset {start}" + (
                    f" ({exc})" if str(exc) else ""
                )
                return
            if isinstance(record, Chunk):
                self.chunks += 1
            self.valid_end = bio.tell()
            yield from inner

    def _chunk_records(self, chunk: Chunk) -> list[McapRecord]:
        """The records of a whole chunk (none yielded unless all of them parse)."""
        data = chunk_data(chunk)
        sub = io.BytesIO(data)
        records: list[McapRecord] = []
        end = 0
        try:
            for record in StreamReader(_WholeReads.of(sub), skip_magic=True).records:
                parsed = self._parse(record)
                if parsed is not None:
                    records.append(parsed)
                end = sub.tell()
        except _TornError:
            if end != len(data):  # not at a record boundary: a record past the chunk end
                raise
        return records

    def _parse(self, record: _Record) -> McapRecord | None:
        if isinstance(record, Message):
            return McapMessage(
                record.channel_id,
                record.sequence,
                record.log_time,
                record.publish_time,
                record.data,
            )
        if isinstance(record, Schema):
            schema = McapSchema(record.id, record.name, record.encoding, record.data.decode())
            self.schemas.setdefault(schema.id, schema)
            return schema
        if isinstance(record, Channel):
            channel = McapChannel(
                record.id,
                record.schema_id,
                record.topic,
                record.message_encoding,
                dict(record.metadata),
            )
            self.channels.setdefault(channel.id, channel)
            return channel
        return None


def type_hash(msgtype: str, msgdef: str, fallback: Typestore | None = None) -> str:
    """The RIHS01 hash of `msgtype` from its embedded definition (with dependencies).

    Args:
        msgtype: rosbags type name.
        msgdef: the ros2msg definition as stored in the bag.
        fallback: typestore asked when the definition does not parse.

    Raises:
        RecorderError: neither the definition nor the fallback gives a hash.
    """
    try:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(msgdef, msgtype))
        return store.hash_rihs01(msgtype)
    except Exception:  # rosbags raises TypesysError and parser errors
        pass
    try:
        if fallback is not None:
            return fallback.hash_rihs01(msgtype)
    except Exception:
        pass
    raise RecorderError(f"cannot compute the type hash of {msgtype} from the bag")


def _storage_file(path: Path) -> tuple[Path, Path]:
    """(bag directory, storage file) of a bag directory or a storage file."""
    if path.is_file():
        return path.parent, path
    if not path.is_dir():
        raise RecorderError(f"bag not found: {path}")
    files = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
    if len(files) != 1:
        raise RecorderError(
            f"{path}: expected one .mcap or .db3 file, found {[f.name for f in files]}"
        )
    return path, files[0]


def mcap_is_closed(path: Path) -> bool:
    """True when an MCAP file ends with the footer magic (its writer closed it)."""
    with path.open("rb") as bio:
        bio.seek(0, 2)
        if bio.tell() < 2 * len(MCAP_MAGIC) + 29:
            return False
        bio.seek(-len(MCAP_MAGIC), 2)
        return bio.read() == MCAP_MAGIC


def needs_recovery(path: Path | str) -> bool:
    """Whether a bag lacks what rosbags needs to open it (a killed recording).

    True when metadata.yaml is missing, is a snapshot of the recorder (custom_data
    `exo_recorder.complete: 'false'`), or the MCAP file has no footer.

    Raises:
        RecorderError: no bag at `path`.
    """
    bag_dir, storage = _storage_file(Path(path))
    meta = bag_dir / METADATA_FILE
    if not meta.is_file():
        return True
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError):
        return True
    custom = info.get("custom_data") or {}
    if custom.get(COMPLETE_KEY) == "false":
        return True
    return storage.suffix == ".mcap" and not mcap_is_closed(storage)


@dataclass(frozen=True)
class RecoveryReport:
    """What `recover` rewrote.

    Attributes:
        source: the damaged storage file.
        output: the recovered bag directory.
        messages: messages written to it.
        topics: topics written.
        chunks: complete MCAP chunks read (0 for sqlite3).
        torn_bytes: bytes of the torn tail that were dropped (0 for sqlite3).
        closed: the source was closed properly after all (nothing was torn).
    """

    source: Path
    output: Path
    messages: int
    topics: int
    chunks: int
    torn_bytes: int
    closed: bool


class _Rewriter:
    """Writes recovered connections and messages into a new bag, with stats."""

    def __init__(self, output: Path, plugin: StoragePlugin, fallback: Typestore | None) -> None:
        self.writer = Writer(output, version=9, storage_plugin=plugin)
        self.writer.open()
        self.fallback = fallback
        self.connections: dict[int, Connection] = {}
        self.stats: dict[str, TopicStats] = {}
        self.messages = 0

    def add(
        self,
        key: int,
        topic: str,
        msgtype: str,
        msgdef: str,
        rihs01: str,
        serialization_format: str,
        qos: Sequence[Qos],
    ) -> None:
        if key in self.connections:
            return
        conn = self.writer.add_connection(
            topic,
            msgtype,
            msgdef=msgdef,
            rihs01=rihs01 or type_hash(msgtype, msgdef, self.fallback),
            serialization_format=serialization_format,
            offered_qos_profiles=qos,
        )
        self.connections[key] = conn
        self.stats.setdefault(topic, _stats_for(msgtype, msgdef))

    def write(self, key: int, timestamp_ns: int, data: bytes) -> bool:
        conn = self.connections.get(key)
        if conn is None:
            return False
        self.writer.write(conn, timestamp_ns, data)
        self.stats[conn.topic].add(data, timestamp_ns)
        self.messages += 1
        return True

    def close(self) -> None:
        self.writer.set_custom_data(COMPLETE_KEY, "true")
        self.writer.set_custom_data("exo_recorder.recovered", "true")
        self.writer.close()


def _stats_for(msgtype: str, msgdef: str) -> TopicStats:
    try:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(msgdef, msgtype))
        return new_topic_stats(store, msgtype)
    except Exception:  # an unparsable definition: counts without stamp gaps
        return TopicStats(msgtype)


def _recover_mcap(source: Path, rewriter: _Rewriter) -> McapScan:
    scan = McapScan(source)
    for record in scan.records():
        if isinstance(record, McapChannel):
            schema = scan.schemas.get(record.schema_id)
            if schema is None:
                continue  # a schemaless channel: nothing to decode it with
            qos = parse_qos(record.metadata.get("offered_qos_profiles", ""))
            rewriter.add(
                record.id, record.topic, schema.name, schema.data, "", record.message_encoding, qos
            )
        elif isinstance(record, McapMessage):
            rewriter.write(record.channel_id, record.log_time_ns, record.data)
    return scan


def _recover_sqlite(source: Path, rewriter: _Rewriter) -> None:
    try:
        conn = sqlite3.connect(f"file:{source}", uri=True)
        try:
            defs = {
                row[0]: (row[1], row[2])
                for row in conn.execute(
                    "SELECT topic_type, encoded_message_definition, type_description_hash"
                    " FROM message_definitions"
                )
            }
            for tid, name, msgtype, fmt, qos_text, digest in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles,"
                " type_description_hash FROM topics ORDER BY id"
            ):
                msgdef, def_hash = defs.get(msgtype, ("", ""))
                rewriter.add(
                    tid, name, msgtype, msgdef, digest or def_hash, fmt, parse_qos(qos_text)
                )
            for tid, timestamp, data in conn.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY id"
            ):
                rewriter.write(tid, timestamp, bytes(data))
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise RecorderError(f"cannot read {source}: {exc}") from None


def recover(
    path: Path | str,
    output: Path | str | None = None,
    *,
    overwrite: bool = False,
    typestore: Typestore | None = None,
) -> RecoveryReport:
    """Rewrite what a killed recording left as a complete bag; see `recover_bag`.

    Returns:
        What was recovered.
    """
    bag_dir, source = _storage_file(Path(path))
    out = Path(output) if output is not None else bag_dir.with_name(bag_dir.name + RECOVERED_SUFFIX)
    if out.resolve() == bag_dir.resolve():
        raise RecorderError("the recovered bag must go to another directory than the source")
    if out.exists():
        if not overwrite:
            raise RecorderError(f"{out} exists already (pass overwrite=True / --overwrite)")
        shutil.rmtree(out)
    mcap = source.suffix == ".mcap"
    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    try:
        rewriter = _Rewriter(out, plugin, typestore)
    except Exception as exc:  # rosbags WriterError, OSError
        raise RecorderError(f"cannot create {out}: {exc}") from None
    scan: McapScan | None = None
    try:
        if mcap:
            scan = _recover_mcap(source, rewriter)
        else:
            _recover_sqlite(source, rewriter)
        rewriter.close()
    except BaseException:
        rewriter.writer.abort()
        shutil.rmtree(out, ignore_errors=True)
        raise
    summary = summary_dict(rewriter.stats, bag=out, storage=plugin.name.lower(), complete=False)
    summary["recovered_from"] = str(source)
    if scan is not None:
        summary["recovery"] = {
            "chunks": scan.chunks,
            "valid_bytes": scan.valid_end,
            "torn_bytes": scan.torn_bytes,
            "stopped_at": scan.stop_reason,
        }
    write_summary(out, summary)
    return RecoveryReport(
        source=source,
        output=out,
        messages=rewriter.messages,
        topics=len(rewriter.connections),
        chunks=scan.chunks if scan else 0,
        torn_bytes=scan.torn_bytes if scan else 0,
        closed=scan.closed if scan else True,
    )


def recover_bag(
    path: Path | str,
    output: Path | str | None = None,
    *,
    overwrite: bool = False,
    typestore: Typestore | None = None,
) -> Path:
    """Rewrite a killed recording as a complete rosbag2 bag and return its directory.

    Args:
        path: the damaged bag directory (or its .mcap / .db3 file).
        output: where to write the recovered bag (default `<bag>_recovered` beside it).
        overwrite: replace `output` when it exists.
        typestore: asked for a type hash when an embedded definition does not parse.

    Returns:
        The recovered bag directory, which rosbags' Reader opens.

    Raises:
        RecorderError: no bag at `path`, not a ros2 MCAP / rosbag2 sqlite3 file, or
            `output` exists and `overwrite` is False.
    """
    return recover(path, output, overwrite=overwrite, typestore=typestore).output


def main(argv: Sequence[str] | None = None) -> int:
    """`bag_recover BAG [BAG ...]`: recover killed recordings; exit 2 on an error."""
    parser = argparse.ArgumentParser(
        prog="bag_recover",
        description="Rewrite a bag left by a killed recorder (MCAP without footer, "
        "sqlite3 without metadata.yaml) as a complete rosbag2 bag <BAG>_recovered.",
    )
    parser.add_argument("bags", nargs="+", type=Path, help="bag directories or storage files")
    parser.add_argument(
        "-o", "--output", type=Path, help="output directory (only with a single bag)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace existing output")
    parser.add_argument("--check", action="store_true", help="only report which bags need recovery")
    parser.add_argument("--force", action="store_true", help="rewrite bags that look complete too")
    args = parser.parse_args(argv)
    if args.output is not None and len(args.bags) > 1:
        parser.error("--output takes a single bag")
    status = 0
    for bag in args.bags:
        try:
            needed = needs_recovery(bag)
            if args.check:
                print(f"{bag}: {'needs recovery' if needed else 'complete'}")
                continue
            if not needed and not args.force:
                print(f"{bag}: complete, nothing to do (--force rewrites it)")
                continue
            rep = recover(bag, args.output, overwrite=args.overwrite)
        except RecorderError as exc:
            print(f"bag_recover: error: {exc}", file=sys.stderr)
            status = 2
            continue
        print(
            f"{rep.source}: {rep.messages} messages on {rep.topics} topics "
            f"({rep.chunks} chunks, {rep.torn_bytes} torn bytes dropped) -> {rep.output}"
        )
    return status


if __name__ == "__main__":
    sys.exit(main())
