"""Recover a rosbag2 bag whose recording was killed (no ROS import).

`ros2 run exo_control bag_recover BAG [BAG ...]` (or `recover_bag(path)`) reads what a
killed recorder left on disk and writes a complete bag beside it, `<BAG>_recovered/`,
with the same topics, types, message definitions, offered QoS, raw CDR bytes and
receive timestamps, plus a `recording_summary.yaml` marked `complete: false`.

* MCAP: the file is scanned record by record from the header: schema, channel and
  message records at the top level or inside complete chunks (decompressed and checked
  against their declared sizes). The scan stops at the data-end record or footer of a
  file that was closed, or at the first record that runs past the end of the file or
  does not parse (the torn tail of a killed write); everything before it is kept. The
  type hash of each channel is recomputed from its embedded message definition.
* sqlite3: the committed rows of the `topics`, `message_definitions` and `messages`
  tables (sqlite rolls an interrupted transaction back when it opens the file).

`needs_recovery(path)` tells whether rosbags can open the bag as it is.
"""

from __future__ import annotations

import argparse
import shutil
import sqlite3
import struct
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Final, NamedTuple

import yaml
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import ReaderError, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import decompress
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_control.recording import (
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

_OP_HEADER: Final = 0x01
_OP_FOOTER: Final = 0x02
_OP_SCHEMA: Final = 0x03
_OP_CHANNEL: Final = 0x04
_OP_MESSAGE: Final = 0x05
_OP_CHUNK: Final = 0x06
_OP_DATA_END: Final = 0x0F
_RECORD_HEAD: Final = struct.Struct("<BQ")
_U16: Final = struct.Struct("<H")
_U32: Final = struct.Struct("<I")
_U64: Final = struct.Struct("<Q")
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
_CHUNK_HEAD: Final = struct.Struct("<QQQI")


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
    """A record runs past the end of its buffer or does not parse."""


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
            self._read_header(bio)
            self.valid_end = bio.tell()
            yield from self._scan_top_level(bio)

    def _read_header(self, bio: BinaryIO) -> None:
        if bio.read(8) != MCAP_MAGIC:
            raise RecorderError(f"{self.path} is not an MCAP file (bad magic)")
        try:
            op, body = _read_record(bio, self.size_bytes)
            if op != _OP_HEADER:
                raise _TornError
            profile, _ = _string(body, 0)
        except _TornError:
            raise RecorderError(f"{self.path}: MCAP header record missing or torn") from None
        if profile != "ros2":
            raise RecorderError(f"{self.path}: MCAP profile {profile!r} is not ros2")

    def _scan_top_level(self, bio: BinaryIO) -> Iterator[McapRecord]:
        while True:
            start = bio.tell()
            if start == self.size_bytes:
                self.stop_reason = "end of file without footer"
                return
            try:
                op, body = _read_record(bio, self.size_bytes)
                if op in (_OP_DATA_END, _OP_FOOTER):
                    self.closed = True
                    self.valid_end = bio.tell()
                    self.stop_reason = "data end" if op == _OP_DATA_END else "footer"
                    return
                if op == _OP_CHUNK:
                    inner = list(self._chunk_records(body))
                else:
                    record = self._parse(op, body)
                    inner = [record] if record is not None else []
            except _TornError as exc:
                self.stop_reason = f"torn record at offset {start}" + (
                    f" ({exc})" if str(exc) else ""
                )
                return
            if op == _OP_CHUNK:
                self.chunks += 1
            self.valid_end = bio.tell()
            yield from inner

    def _chunk_records(self, body: bytes) -> Iterator[McapRecord]:
        if len(body) < _CHUNK_HEAD.size:
            raise _TornError("short chunk")
        _, _, uncompressed_size, crc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, pos = _string(body, _CHUNK_HEAD.size)
        if pos + 8 > len(body):
            raise _TornError("short chunk")
        (compressed_size,) = _U64.unpack_from(body, pos)
        pos += 8
        if pos + compressed_size > len(body):
            raise _TornError("chunk data past its record")
        try:
            raw = decompress(body[pos : pos + compressed_size], compression, uncompressed_size, crc)
        except (ReaderError, ValueError, RuntimeError, OSError) as exc:
            raise _TornError(f"chunk does not decompress: {exc}") from None
        sub = BytesIO(raw)
        records: list[McapRecord] = []
        while sub.tell() < len(raw):
            op, rec = _read_record(sub, len(raw))
            parsed = self._parse(op, rec)
            if parsed is not None:
                records.append(parsed)
        return iter(records)

    def _parse(self, op: int, body: bytes) -> McapRecord | None:
        try:
            if op == _OP_MESSAGE:
                channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body, 0)
                return McapMessage(
                    channel_id, sequence, log_time, publish_time, body[_MESSAGE_HEAD.size :]
                )
            if op == _OP_SCHEMA:
                (schema_id,) = _U16.unpack_from(body, 0)
                name, pos = _string(body, 2)
                encoding, pos = _string(body, pos)
                data, _ = _string(body, pos)
                schema = McapSchema(schema_id, name, encoding, data)
                self.schemas.setdefault(schema_id, schema)
                return schema
            if op == _OP_CHANNEL:
                channel_id, schema_id = struct.unpack_from("<HH", body, 0)
                topic, pos = _string(body, 4)
                encoding, pos = _string(body, pos)
                metadata = _string_map(body, pos)
                channel = McapChannel(channel_id, schema_id, topic, encoding, metadata)
                self.channels.setdefault(channel_id, channel)
                return channel
        except (struct.error, UnicodeDecodeError) as exc:
            raise _TornError(f"record 0x{op:02x} does not parse: {exc}") from None
        if op == 0x00:
            raise _TornError("opcode 0 (zero-filled tail)")
        return None


def _read_record(bio: BinaryIO, end: int) -> tuple[int, bytes]:
    start = bio.tell()
    head = bio.read(_RECORD_HEAD.size)
    if len(head) < _RECORD_HEAD.size:
        raise _TornError("record header past the end")
    op, length = _RECORD_HEAD.unpack(head)
    if start + _RECORD_HEAD.size + length > end:
        raise _TornError(f"record 0x{op:02x} of {length} bytes past the end")
    body = bio.read(length)
    if len(body) != length:
        raise _TornError("short read")
    return op, body


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + length > len(buf):
        raise struct.error("string past the end of its record")
    return buf[pos : pos + length].decode(), pos + length


def _string_map(buf: bytes, pos: int) -> dict[str, str]:
    (length,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + length
    if end > len(buf):
        raise struct.error("map past the end of its record")
    out: dict[str, str] = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    return out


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
