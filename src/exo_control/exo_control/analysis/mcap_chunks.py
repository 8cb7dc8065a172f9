"""MCAP chunk walker: the raw messages of chosen topics, as numpy rows, via the `mcap` API.

`read_index` reads an MCAP file's summary (`mcap.reader.make_reader(...).get_summary()`);
`chunk_messages` then reads each chunk record at the offset its chunk index gives, with
`mcap.stream_reader.StreamReader`, checks and decompresses it (`chunk_data`, also used by
`exo_control.recording.recover`), walks its records with one `struct` call each and cuts the
message data out with numpy: one array per chunk, channel and message length, no Python
object per message. (`StreamReader` makes one per record: 8.4 s of CPU for the 1.8M
messages of bench/analysis_throughput.py's 10-minute bag, whose whole read and decode
takes 1.3 s this way.)

Invariants:

* Messages come in file order (chunks by ascending offset), not in log-time order: the
  caller restores arrival order (`topic_table` sorts by receive time, stably).
* A chunk is used only whole: its decompressed size must equal the size it declares, its
  CRC must match when the writer set one, and its records must tile it exactly, else
  `ChunkError` is raised before any of its rows are yielded (rows of earlier chunks
  have been: a caller that falls back must start the topic again).
* A walk that ends normally has yielded, per wanted channel, as many messages as the
  summary's statistics count for it (when the file records per-channel counts), else
  `ChunkError`: no message recorded in the file is silently missing.
* A channel is wanted when its topic is asked for with its schema's type name.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator, Mapping
from typing import BinaryIO, Final, NamedTuple

import lz4.frame
import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex
from mcap.stream_reader import StreamReader
from numpy.typing import NDArray

from exo_control.errors import AnalysisError

_RECORD_LENGTH: Final = struct.Struct("<xQ")
_MESSAGE_OP: Final = 0x05
#: Message record: opcode u8, length u64, channel u16, sequence u32, log time u64,
#: publish time u64, then the data.
_MESSAGE_HEADER: Final = 1 + 8 + 2 + 4 + 8 + 8
#: What the mcap library and the decompressors raise on a malformed file.
_FORMAT_ERRORS: Final = (McapError, struct.error, ValueError, zstandard.ZstdError, RuntimeError)


class ChunkError(AnalysisError):
    """An MCAP file whose chunks cannot be walked directly (no index, or malformed)."""


class McapIndex(NamedTuple):
    """What `chunk_messages` needs of an MCAP file's summary.

    Attributes:
        topics: Channel id to (topic, type name of its schema; "" without a schema).
        chunks: The chunk indexes in file order.
        message_counts: Channel id to its message count; empty when the file has none.
    """

    topics: Mapping[int, tuple[str, str]]
    chunks: tuple[ChunkIndex, ...]
    message_counts: Mapping[int, int]

    def channels_of(self, topics: Mapping[str, str]) -> dict[int, str]:
        """Channel id to topic for the channels of `topics` (topic name to type name)."""
        return {
            cid: topic
            for cid, (topic, msgtype) in self.topics.items()
            if topics.get(topic) == msgtype
        }


class ChunkRows(NamedTuple):
    """Messages of one topic and one length from one chunk.

    Attributes:
        topic: Topic name.
        rows: Array (n, length) of the raw CDR messages.
        log_time_ns: Their log (receive) times, (n,).
    """

    topic: str
    rows: NDArray[np.uint8]
    log_time_ns: NDArray[np.int64]


def read_index(bio: BinaryIO) -> McapIndex:
    """Read the summary of an indexed MCAP file.

    Args:
        bio: The file, opened for binary reading (seekable).

    Raises:
        ChunkError: The file has no summary, no chunk index, or a summary that does not
            parse.
    """
    try:
        summary = make_reader(bio).get_summary()
    except _FORMAT_ERRORS as exc:
        msg = f"MCAP summary unreadable: {exc}"
        raise ChunkError(msg) from None
    if summary is None or not summary.chunk_indexes:
        msg = "MCAP file without a chunk index"
        raise ChunkError(msg)
    schemas = {sid: schema.name for sid, schema in summary.schemas.items()}
    topics = {
        cid: (channel.topic, schemas.get(channel.schema_id, ""))
        for cid, channel in summary.channels.items()
    }
    stats = summary.statistics
    counts = dict(stats.channel_message_counts) if stats is not None else {}
    chunks = tuple(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset))
    return McapIndex(topics, chunks, counts)


def _gather(arr: NDArray[np.uint8], offsets: NDArray[np.int64], width: int) -> NDArray[np.uint8]:
    """Rows of `width` bytes starting at `offsets` (copied, without an index per byte)."""
    if width == 0:
        return np.empty((offsets.shape[0], 0), dtype=np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    rows: NDArray[np.uint8] = windows[offsets]
    return rows


def _read_chunk(bio: BinaryIO, entry: ChunkIndex) -> bytes:
    """The decompressed, checked records of the chunk that `entry` indexes."""
    bio.seek(entry.chunk_start_offset)
    try:
        record = next(iter(StreamReader(bio, skip_magic=True, emit_chunks=True).records), None)
    except _FORMAT_ERRORS as exc:
        msg = f"chunk at offset {entry.chunk_start_offset} unreadable: {exc}"
        raise ChunkError(msg) from None
    if not isinstance(record, Chunk):
        msg = f"no chunk record at offset {entry.chunk_start_offset}"
        raise ChunkError(msg)
    return chunk_data(record)


def chunk_data(chunk: Chunk) -> bytes:
    """The records of a chunk: its data decompressed, their size and CRC checked.

    Raises:
        ChunkError: An unknown compression, data that do not decompress, a size other
            than the one the chunk declares, or a CRC mismatch (when the writer set one).
    """
    try:
        if chunk.compression == "":
            data = chunk.data
        elif chunk.compression == "zstd":
            data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            data = bytes(lz4.frame.decompress(chunk.data))
        else:
            msg = f"unsupported chunk compression {chunk.compression!r}"
            raise ChunkError(msg)
    except _FORMAT_ERRORS as exc:
        msg = f"chunk does not decompress: {exc}"
        raise ChunkError(msg) from None
    if len(data) != chunk.uncompressed_size:
        msg = f"chunk of {len(data)} bytes, {chunk.uncompressed_size} declared"
        raise ChunkError(msg)
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        msg = "chunk CRC mismatch"
        raise ChunkError(msg)
    return data


def chunk_messages(
    bio: BinaryIO, index: McapIndex, topics: Mapping[str, str]
) -> Iterator[ChunkRows]:
    """Yield the messages of `topics` chunk by chunk, as rows per topic and length.

    Args:
        bio: The MCAP file, opened for binary reading.
        index: Its summary (`read_index`).
        topics: Topic name to message type name.

    Raises:
        ChunkError: A chunk is malformed, or the chunks hold fewer or more messages of a
            wanted channel than the statistics count.
    """
    wanted = index.channels_of(topics)
    if not wanted:
        return
    seen = dict.fromkeys(wanted, 0)
    unpack = _RECORD_LENGTH.unpack_from
    for entry in index.chunks:
        in_chunk = entry.message_index_offsets
        if in_chunk and not any(cid in in_chunk for cid in wanted):
            continue
        data = _read_chunk(bio, entry)
        size = len(data)
        starts: list[int] = []
        add = starts.append
        pos = 0
        try:
            while pos < size:
                add(pos)
                pos += 9 + unpack(data, pos)[0]
        except struct.error:
            msg = f"chunk at offset {entry.chunk_start_offset}: torn record"
            raise ChunkError(msg) from None
        if pos != size or not starts:
            msg = f"chunk at offset {entry.chunk_start_offset}: records do not tile it"
            raise ChunkError(msg)
        arr = np.frombuffer(data, dtype=np.uint8)
        start = np.asarray(starts, dtype=np.int64)
        start = start[arr[start] == _MESSAGE_OP]
        if start.size == 0:
            continue
        if int(start[-1]) + _MESSAGE_HEADER > size:
            msg = f"chunk at offset {entry.chunk_start_offset}: short message record"
            raise ChunkError(msg)
        length = _gather(arr, start + 1, 8).view("<u8")[:, 0].astype(np.int64) - 22
        channel = _gather(arr, start + 9, 2).view("<u2")[:, 0]
        log_time = _gather(arr, start + 15, 8).view("<u8")[:, 0].astype(np.int64)
        if np.any(length < 0):
            msg = f"chunk at offset {entry.chunk_start_offset}: short message record"
            raise ChunkError(msg)
        for cid in np.unique(channel).tolist():
            if cid not in wanted:
                continue
            sel = channel == cid
            lens = length[sel]
            offs = start[sel] + _MESSAGE_HEADER
            times = log_time[sel]
            seen[cid] += int(lens.shape[0])
            for width in np.unique(lens).tolist():
                same = lens == width
                if same.all():
                    yield ChunkRows(wanted[cid], _gather(arr, offs, width), times)
                else:
                    yield ChunkRows(wanted[cid], _gather(arr, offs[same], width), times[same])
    if index.message_counts:
        short = {c: n for c, n in seen.items() if index.message_counts.get(c, 0) != n}
        if short:
            msg = f"chunks hold other message counts than the statistics: {short}"
            raise ChunkError(msg)
