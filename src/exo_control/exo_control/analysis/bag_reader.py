"""Read exoskeleton bags (rosbag2, MCAP or sqlite3) into numpy arrays with rosbags.

No rclpy: exo_msgs types are registered from their ``.msg`` files (`exo_typestore`), or
from the definitions stored in the bag when those files are not found or differ.

Speed comes from two choices, measured on a 10-minute 1 kHz bag (bench/
analysis_throughput.py):

* Messages are gathered as raw CDR bytes and decoded in bulk. A message type without
  nested sequences of messages has a *layout*: where each numeric field sits, given the
  sequence lengths and strings of one sample (`MessageLayout`). Every message whose
  length and layout-determining bytes (encapsulation, sequence lengths, string lengths and
  contents) equal those of the sample decodes with one structured numpy view; the others
  get their own layout. Types that have no layout (``/diagnostics``) are deserialized per
  message with rosbags' ``deserialize_cdr``.
* Arrival order is restored per topic with a stable sort on the receive timestamp, so
  an indexed MCAP file is read chunk by chunk, in file order: each chunk is located and
  decompressed as rosbags' reader does it, its records are walked with one ``struct``
  call each and the message data are cut out with numpy, never becoming Python objects.
  Any other storage (sqlite3, per-message compression, an unindexed or odd MCAP file)
  goes through rosbags' message iterators.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, NamedTuple, cast

import apsw
import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Connection, Nodetype
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader, decompress
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_control import typestore
from exo_control.analysis.series import (
    CANONICAL_JOINTS,
    DEFAULT_STATUS_NAMES,
    BagInfo,
    CableTensionSeries,
    DiagnosticSample,
    DiagnosticSeries,
    ExoBagData,
    FootplateSeries,
    GaitPhaseSeries,
    JointReferenceSeries,
    JointStateSeries,
    SupervisorSeries,
    TorqueCommandSeries,
)
from exo_control.errors import AnalysisError
from exo_core import interfaces
from exo_core.errors import ConfigError
from exo_core.interfaces import Mode

#: Called with (messages read, messages expected) while reading.
ProgressCallback = Callable[[int, int], None]

#: Messages gathered per topic before they are decoded (bounds the raw-bytes memory).
CHUNK_MESSAGES: Final = 131_072
#: Layouts remembered per topic; a topic with more distinct layouts still decodes.
MAX_LAYOUTS: Final = 32
#: New layouts tolerated per chunk before the rest of the chunk goes message by message.
MAX_NEW_LAYOUTS_PER_CHUNK: Final = 64
#: Trailing bytes tolerated after the last field (rclpy may pad beyond the CDR size).
MAX_TRAILING_BYTES: Final = 8
_PROGRESS_EVERY: Final = 16_384

_DTYPE_CODES: Final[dict[str, str]] = {
    "bool": "?",
    "byte": "u1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float32": "f4",
    "float64": "f8",
}


class TopicSpec(NamedTuple):
    """A topic the analysis knows, by role."""

    role: str
    topic: str
    msgtype: str
    required: bool = False


#: The topics of the graph, by role (the role is the key of ``--topics ROLE=TOPIC``).
DEFAULT_TOPICS: Final[tuple[TopicSpec, ...]] = (
    TopicSpec("joint_states", interfaces.JOINT_STATES, "sensor_msgs/msg/JointState", required=True),
    TopicSpec("joint_reference", interfaces.JOINT_REFERENCE, "exo_msgs/msg/JointReference"),
    TopicSpec(
        "joint_torque_command", interfaces.JOINT_TORQUE_COMMAND, "exo_msgs/msg/JointTorqueCommand"
    ),
    TopicSpec("supervisor_state", interfaces.SUPERVISOR_STATE, "exo_msgs/msg/SupervisorState"),
    TopicSpec("cable_tensions", interfaces.CABLE_TENSIONS, "exo_msgs/msg/CableTensions"),
    TopicSpec("footplate_left", interfaces.FOOTPLATE_LEFT, "exo_msgs/msg/FootplateReading"),
    TopicSpec("footplate_right", interfaces.FOOTPLATE_RIGHT, "exo_msgs/msg/FootplateReading"),
    TopicSpec("gait_phase", interfaces.GAIT_PHASE, "exo_msgs/msg/GaitPhase"),
    TopicSpec("diagnostics", interfaces.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"),
)


# --------------------------------------------------------------------------- typestore


find_msg_dirs = typestore.find_msg_dirs


def exo_typestore(msg_dirs: Sequence[Path | str] | None = None) -> Typestore:
    """The ROS 2 Jazzy typestore with exo_msgs registered (`exo_control.typestore`).

    Raises:
        AnalysisError: No directory with exo_msgs ``.msg`` files, or one that does not parse.
    """
    try:
        return typestore.exo_typestore(msg_dirs)
    except ConfigError as exc:
        raise AnalysisError(str(exc)) from None


def _store_for_connection(base: Typestore, conn: Connection) -> Typestore:
    """Return a typestore that decodes `conn`: `base`, or one built from the bag's msgdef.

    The bag's own definition wins when the type is unknown to `base` or its RIHS01 hash
    differs from the one recorded (the bag was recorded with another exo_msgs version).

    Raises:
        AnalysisError: The type is unknown and the bag carries no usable definition.
    """
    known = conn.msgtype in base.fielddefs
    if known and (not conn.digest or _rihs01(base, conn.msgtype) in {None, conn.digest}):
        return base
    text = conn.msgdef.data if conn.msgdef is not None else ""
    if not text:
        if known:
            return base
        msg = f"type {conn.msgtype} of {conn.topic} is unknown and the bag holds no definition"
        raise AnalysisError(msg)
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(get_types_from_msg(text, conn.msgtype))
    except (TypesysError, ValueError) as exc:
        msg = f"cannot use the definition of {conn.msgtype} stored in the bag: {exc}"
        raise AnalysisError(msg) from None
    return store


def _rihs01(store: Typestore, msgtype: str) -> str | None:
    try:
        return store.hash_rihs01(msgtype)
    except (TypesysError, KeyError, ValueError):
        return None


# --------------------------------------------------------------------------- CDR layouts


class LayoutError(AnalysisError):
    """A message does not decode with the CDR layout of its type (truncated or corrupt)."""


class _NotFlatError(Exception):
    """The type nests messages inside arrays or sequences: no fixed layout."""


class Leaf(NamedTuple):
    """A numeric field of a `MessageLayout`.

    Attributes:
        path: Dotted field path, e.g. ``header.stamp.sec``.
        offset: Byte offset in the raw message (encapsulation header included).
        code: numpy dtype code without byte order (``f8``, ``u4``, ``?``).
        shape: ``()`` for a scalar, ``(k,)`` for an array or a sequence of k elements.
    """

    path: str
    offset: int
    code: str
    shape: tuple[int, ...]


class MessageLayout(NamedTuple):
    """Where each field of a message sits, given the bytes that fix the layout.

    Attributes:
        size: Length in bytes of the messages with this layout.
        leaves: Numeric fields.
        strings: String fields and their values (a tuple for string arrays/sequences).
        fixed_index: Byte positions that determine the layout and the strings.
        fixed_bytes: Their values.
        fixed_runs: The same positions as merged (start, stop) ranges.
        record: Structured dtype of one message (itemsize `size`).
    """

    size: int
    leaves: tuple[Leaf, ...]
    strings: tuple[tuple[str, str | tuple[str, ...]], ...]
    fixed_index: NDArray[np.intp]
    fixed_bytes: NDArray[np.uint8]
    fixed_runs: tuple[tuple[int, int], ...]
    record: np.dtype[np.void]

    def leaf(self, path: str) -> Leaf:
        """Return the numeric field at `path`.

        Raises:
            KeyError: No such numeric field.
        """
        for item in self.leaves:
            if item.path == path:
                return item
        raise KeyError(path)

    def matches(self, rows: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """Tell which rows (messages of length `size`) share this layout.

        Args:
            rows: Array (n, size) of raw messages.

        Returns:
            Boolean array (n,).
        """
        ok = np.ones(rows.shape[0], dtype=np.bool_)
        pos = 0
        for start, stop in self.fixed_runs:
            width = stop - start
            # Compare each run as one opaque value: several times faster than byte-wise.
            ref = self.fixed_bytes[pos : pos + width].view(f"V{width}")[0]
            pos += width
            ok &= np.ascontiguousarray(rows[:, start:stop]).view(f"V{width}")[:, 0] == ref
        return ok


class _Walker:
    """Walk one CDR message along its type definition, recording its layout."""

    def __init__(self, fielddefs: Mapping[str, Any], raw: bytes) -> None:
        if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
            msg = "invalid or unsupported CDR encapsulation"
            raise LayoutError(msg)
        self.fielddefs = fielddefs
        self.raw = raw
        self.little = raw[1] == 1
        self.pos = 4
        self.leaves: list[Leaf] = []
        self.strings: list[tuple[str, str | tuple[str, ...]]] = []
        self.fixed: list[tuple[int, int]] = [(0, 4)]

    def _align(self, size: int) -> None:
        self.pos = 4 + -(-(self.pos - 4) // size) * size

    def _need(self, size: int) -> None:
        if self.pos + size > len(self.raw):
            msg = f"message truncated: {len(self.raw)} bytes, field needs {self.pos + size}"
            raise LayoutError(msg)

    def _uint32(self) -> int:
        self._align(4)
        self._need(4)
        value = int.from_bytes(
            self.raw[self.pos : self.pos + 4], "little" if self.little else "big"
        )
        self.fixed.append((self.pos, self.pos + 4))
        self.pos += 4
        return value

    def _string(self) -> str:
        length = self._uint32()
        if length == 0:
            msg = "string without terminator"
            raise LayoutError(msg)
        self._need(length)
        try:
            text = self.raw[self.pos : self.pos + length - 1].decode()
        except UnicodeDecodeError as exc:
            msg = f"string is not UTF-8: {exc}"
            raise LayoutError(msg) from None
        self.fixed.append((self.pos, self.pos + length))
        self.pos += length
        return text

    def _primitive(self, path: str, basename: str, count: int | None) -> None:
        code = _DTYPE_CODES.get(basename)
        if code is None:
            msg = f"type {basename} has no fixed layout"
            raise _NotFlatError(msg)
        size = np.dtype(code).itemsize
        shape: tuple[int, ...] = () if count is None else (count,)
        items = 1 if count is None else count
        if items:
            self._align(size)
            self._need(size * items)
        self.leaves.append(Leaf(path, self.pos, code, shape))
        self.pos += size * items

    def walk(self, typename: str, prefix: str = "") -> None:
        """Walk the fields of `typename` from the current position."""
        try:
            fields = self.fielddefs[typename][1]
        except KeyError:
            msg = f"type {typename} is not in the typestore"
            raise LayoutError(msg) from None
        for fname, desc in fields:
            path = f"{prefix}{fname}"
            node = desc[0]
            if node == Nodetype.BASE:
                basename = desc[1][0]
                if basename == "string":
                    self.strings.append((path, self._string()))
                else:
                    self._primitive(path, basename, None)
            elif node == Nodetype.NAME:
                self.walk(desc[1], f"{path}.")
            elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                sub, length = desc[1]
                if sub[0] != Nodetype.BASE:
                    msg = f"{path} nests messages"
                    raise _NotFlatError(msg)
                count = int(length) if node == Nodetype.ARRAY else self._uint32()
                if sub[1][0] == "string":
                    self.strings.append((path, tuple(self._string() for _ in range(count))))
                else:
                    self._primitive(path, sub[1][0], count)
            else:
                msg = f"{path}: unsupported node type {node}"
                raise _NotFlatError(msg)

    def layout(self) -> MessageLayout:
        """Return the layout of the walked message."""
        trailing = len(self.raw) - self.pos
        if trailing < 0 or trailing > MAX_TRAILING_BYTES:
            msg = f"CDR size mismatch: {len(self.raw)} bytes, fields end at {self.pos}"
            raise LayoutError(msg)
        runs: list[tuple[int, int]] = []
        for start, stop in sorted(self.fixed):
            if runs and start <= runs[-1][1]:
                runs[-1] = (runs[-1][0], max(runs[-1][1], stop))
            elif stop > start:
                runs.append((start, stop))
        index = np.concatenate([np.arange(a, b, dtype=np.intp) for a, b in runs])
        raw = np.frombuffer(self.raw, dtype=np.uint8)
        order = "<" if self.little else ">"
        names: list[str] = []
        formats: list[Any] = []
        offsets: list[int] = []
        for leaf in self.leaves:
            if 0 in leaf.shape:
                continue
            fmt = f"{order}{leaf.code}" if np.dtype(leaf.code).itemsize > 1 else leaf.code
            names.append(leaf.path)
            formats.append((fmt, leaf.shape) if leaf.shape else fmt)
            offsets.append(leaf.offset)
        record = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": len(self.raw)}
        )
        return MessageLayout(
            size=len(self.raw),
            leaves=tuple(self.leaves),
            strings=tuple(self.strings),
            fixed_index=index,
            fixed_bytes=raw[index].copy(),
            fixed_runs=tuple(runs),
            record=record,
        )


def is_flat(fielddefs: Mapping[str, Any], typename: str) -> bool:
    """Tell whether `typename` has a fixed layout (no messages nested in sequences).

    Args:
        fielddefs: ``Typestore.fielddefs``.
        typename: Message type, e.g. ``sensor_msgs/msg/JointState``.

    Returns:
        True if `build_layout` can describe its messages.
    """
    for _, desc in fielddefs[typename][1]:
        if desc[0] == Nodetype.NAME:
            if not is_flat(fielddefs, desc[1]):
                return False
        elif desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            sub = desc[1][0]
            if sub[0] != Nodetype.BASE or (sub[1][0] not in _DTYPE_CODES and sub[1][0] != "string"):
                return False
        elif desc[0] == Nodetype.BASE and (
            desc[1][0] not in _DTYPE_CODES and desc[1][0] != "string"
        ):
            return False
    return True


def build_layout(store: Typestore, msgtype: str, raw: bytes) -> MessageLayout:
    """Describe the layout of one raw CDR message.

    Args:
        store: Typestore that knows `msgtype`.
        msgtype: Message type name.
        raw: Serialized message, encapsulation header included.

    Returns:
        The layout shared by every message with the same fixed bytes.

    Raises:
        LayoutError: The message is truncated, corrupt, or its type has no layout.
    """
    walker = _Walker(store.fielddefs, bytes(raw))
    try:
        walker.walk(msgtype)
    except _NotFlatError as exc:
        msg = f"{msgtype} has no fixed layout: {exc}"
        raise LayoutError(msg) from None
    return walker.layout()


# --------------------------------------------------------------------------- topic tables


@dataclass(frozen=True)
class StringColumn:
    """A string field over the messages of a topic, as codes into distinct values."""

    values: tuple[str | tuple[str, ...], ...]
    codes: NDArray[np.int32]

    def row(self, index: int) -> str | tuple[str, ...]:
        """Return the value of message `index`."""
        return self.values[int(self.codes[index])]

    def as_str(self) -> tuple[str, ...]:
        """Return the values of a scalar string field, one per message."""
        vals = [v if isinstance(v, str) else ",".join(v) for v in self.values]
        return tuple(vals[int(c)] for c in self.codes)


@dataclass(frozen=True)
class TopicTable:
    """The messages of one topic, decoded into columns, in receive order.

    Attributes:
        topic: Topic name.
        msgtype: Message type.
        receive_ns: Bag (receive) timestamps.
        numeric: Dotted field path to an array (n,) or (n, k); a sequence whose length
            varies between messages is float64 (n, max k) padded with NaN.
        strings: Dotted field path to the string column.
        messages: Deserialized messages, only for types without a fixed layout.
        dropped: Messages that did not decode.
        constants: Integer constants of the type (name to value), as decoded with.
    """

    topic: str
    msgtype: str
    receive_ns: NDArray[np.int64]
    numeric: Mapping[str, NDArray[Any]]
    strings: Mapping[str, StringColumn]
    messages: tuple[object, ...] = ()
    dropped: int = 0
    constants: Mapping[str, int] = field(default_factory=dict)

    def constant_names(self, prefix: str) -> dict[int, str]:
        """Value to name (without `prefix`) of the constants starting with `prefix`."""
        consts = self.constants.items()
        return {v: k.removeprefix(prefix) for k, v in consts if k.startswith(prefix)}

    @property
    def count(self) -> int:
        """Number of decoded messages."""
        return int(self.receive_ns.shape[0])

    def stamp_ns(self, prefix: str = "header.stamp") -> NDArray[np.int64]:
        """Combine ``<prefix>.sec`` and ``<prefix>.nanosec`` into int64 nanoseconds."""
        sec = self.numeric[f"{prefix}.sec"].astype(np.int64)
        nsec = self.numeric[f"{prefix}.nanosec"].astype(np.int64)
        return cast("NDArray[np.int64]", sec * 1_000_000_000 + nsec)

    def floats(self, path: str) -> NDArray[np.float64]:
        """Return a numeric field as float64."""
        return np.asarray(self.numeric[path], dtype=np.float64)


class _Piece(NamedTuple):
    """Messages of one layout: their row numbers in the topic and their columns."""

    rows: NDArray[np.intp]
    numeric: dict[str, NDArray[Any]]
    strings: dict[str, str | tuple[str, ...]]

    @property
    def where(self) -> NDArray[np.intp] | slice:
        """The rows as a slice when they are consecutive (cheaper to assign to)."""
        rows = self.rows
        span = int(rows[-1]) - int(rows[0]) + 1 if rows.size else -1
        if span == rows.size and (rows.size < 3 or bool(np.all(np.diff(rows) == 1))):
            return slice(int(rows[0]), int(rows[-1]) + 1)
        return rows


class _Accumulator:
    """Gather one topic's raw messages and decode them chunk by chunk."""

    def __init__(self, topic: str, msgtype: str, store: Typestore) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.store = store
        self.flat = is_flat(store.fielddefs, msgtype)
        self.raws: list[bytes] = []
        self.stamps: list[int] = []
        self.receive: list[NDArray[np.int64]] = []
        self.pieces: list[_Piece] = []
        self.layouts: list[MessageLayout] = []
        self.messages: list[object] = []
        self.kept: list[NDArray[np.intp]] = []
        self.blocks: list[tuple[NDArray[np.uint8], NDArray[np.int64]]] = []
        self.block_rows = 0
        self.offset = 0
        self.dropped = 0

    def add_block(self, rows: NDArray[np.uint8], receive_ns: NDArray[np.int64]) -> None:
        """Take messages of one length as rows of an array (n, length)."""
        self.blocks.append((rows, receive_ns))
        self.block_rows += rows.shape[0]
        if self.block_rows >= CHUNK_MESSAGES:
            self.flush_blocks()

    def flush_blocks(self) -> None:
        """Decode the gathered row blocks, grouped by message length."""
        blocks, self.blocks = self.blocks, []
        self.block_rows = 0
        if not blocks:
            return
        self.receive.append(np.concatenate([r for _, r in blocks]))
        count = sum(b.shape[0] for b, _ in blocks)
        if not self.flat:
            self._decode_objects([row.tobytes() for b, _ in blocks for row in b])
            self.offset += count
            return
        starts = np.cumsum([0] + [b.shape[0] for b, _ in blocks])
        for size in sorted({b.shape[1] for b, _ in blocks}):
            sel = [k for k, (b, _) in enumerate(blocks) if b.shape[1] == size]
            rows = (
                blocks[sel[0]][0] if len(sel) == 1 else np.concatenate([blocks[k][0] for k in sel])
            )
            idx = np.concatenate([np.arange(starts[k], starts[k + 1], dtype=np.intp) for k in sel])
            self._decode_rows(rows, idx)
        self.offset += count

    def flush(self) -> None:
        """Decode the gathered messages and release their bytes."""
        if not self.raws:
            return
        # Copy and clear rather than rebind: the read loop holds the bound appends.
        raws = self.raws[:]
        self.raws.clear()
        stamps = self.stamps[:]
        self.stamps.clear()
        self.receive.append(np.asarray(stamps, dtype=np.int64))
        if self.flat:
            self._decode_flat(raws)
        else:
            self._decode_objects(raws)
        self.offset += len(raws)

    def _decode_objects(self, raws: list[bytes]) -> None:
        keep: list[int] = []
        for i, raw in enumerate(raws):
            try:
                self.messages.append(self.store.deserialize_cdr(raw, self.msgtype))
            except (SerdeError, ValueError, KeyError, IndexError, TypeError):
                self.dropped += 1
                continue
            keep.append(self.offset + i)
        self.kept.append(np.asarray(keep, dtype=np.intp))

    def _decode_flat(self, raws: list[bytes]) -> None:
        count = len(raws)
        lengths = np.fromiter(map(len, raws), dtype=np.int64, count=count)
        for size in np.unique(lengths).tolist():
            if lengths[0] == size and count and np.all(lengths == size):
                idx = np.arange(count, dtype=np.intp)
                buf = b"".join(raws)
            else:
                idx = np.flatnonzero(lengths == size).astype(np.intp)
                buf = b"".join([raws[i] for i in idx.tolist()])
            rows = np.frombuffer(buf, dtype=np.uint8).reshape(idx.size, size)
            self._decode_rows(rows, idx)

    def _decode_rows(self, rows: NDArray[np.uint8], idx: NDArray[np.intp]) -> None:
        pending = np.arange(rows.shape[0], dtype=np.intp)
        size = rows.shape[1]
        for layout in self.layouts:
            if pending.size == 0:
                return
            if layout.size == size:
                pending = self._take(layout, rows, idx, pending)
        new = 0
        while pending.size:
            first = pending[:1]
            try:
                layout = build_layout(self.store, self.msgtype, rows[int(first[0])].tobytes())
            except LayoutError:
                self.dropped += 1
                pending = pending[1:]
                continue
            new += 1
            if len(self.layouts) < MAX_LAYOUTS:
                self.layouts.append(layout)
            if new > MAX_NEW_LAYOUTS_PER_CHUNK:
                # Layouts change from message to message: decode one at a time.
                self._take(layout, rows, idx, first, check=False)
                pending = pending[1:]
            else:
                pending = self._take(layout, rows, idx, pending)

    def _take(
        self,
        layout: MessageLayout,
        rows: NDArray[np.uint8],
        idx: NDArray[np.intp],
        pending: NDArray[np.intp],
        *,
        check: bool = True,
    ) -> NDArray[np.intp]:
        """Decode the pending rows that match `layout`; return the rows left."""
        whole = pending.size == rows.shape[0]
        sub = rows if whole else rows[pending]
        ok = layout.matches(sub) if check else np.ones(sub.shape[0], dtype=np.bool_)
        if not ok.any():
            return pending
        all_ok = bool(ok.all())
        sel = sub if all_ok else sub[ok]
        records = np.ascontiguousarray(sel).reshape(-1).view(layout.record)
        numeric: dict[str, NDArray[Any]] = {}
        for leaf in layout.leaves:
            if 0 in leaf.shape:
                numeric[leaf.path] = np.empty((sel.shape[0], *leaf.shape), dtype=leaf.code)
            else:
                numeric[leaf.path] = np.array(records[leaf.path], dtype=leaf.code)
        taken = pending if all_ok else pending[ok]
        self.pieces.append(_Piece(idx[taken] + self.offset, numeric, dict(layout.strings)))
        return pending[~ok] if not all_ok else pending[:0]

    def table(self) -> TopicTable:
        """Assemble the decoded chunks into one `TopicTable`, sorted by receive time."""
        self.flush()
        self.flush_blocks()
        total = self.offset
        receive = np.concatenate(self.receive) if self.receive else np.empty(0, dtype=np.int64)
        if not self.flat:
            kept = np.concatenate(self.kept) if self.kept else np.empty(0, dtype=np.intp)
            rec = receive[kept]
            order = np.argsort(rec, kind="stable")
            msgs = tuple(self.messages[i] for i in order.tolist())
            return TopicTable(
                self.topic, self.msgtype, rec[order], {}, {}, msgs, self.dropped, self._consts()
            )
        numeric, strings, covered = _assemble(self.pieces, total)
        keep = np.flatnonzero(covered) if not covered.all() else None
        if keep is not None:
            receive = receive[keep]
            numeric = {k: v[keep] for k, v in numeric.items()}
            strings = {k: StringColumn(v.values, v.codes[keep]) for k, v in strings.items()}
        if receive.size > 1 and np.any(np.diff(receive) < 0):
            order = np.argsort(receive, kind="stable")
            receive = receive[order]
            numeric = {k: v[order] for k, v in numeric.items()}
            strings = {k: StringColumn(v.values, v.codes[order]) for k, v in strings.items()}
        return TopicTable(
            self.topic, self.msgtype, receive, numeric, strings, (), self.dropped, self._consts()
        )

    def _consts(self) -> dict[str, int]:
        consts = self.store.fielddefs.get(self.msgtype, ([], []))[0]
        return {
            name: int(value)
            for name, _, value in consts
            if isinstance(value, int) and not isinstance(value, bool)
        }


def _assemble(
    pieces: Sequence[_Piece], total: int
) -> tuple[dict[str, NDArray[Any]], dict[str, StringColumn], NDArray[np.bool_]]:
    index = [p.where for p in pieces]
    covered = np.zeros(total, dtype=np.bool_)
    for ix in index:
        covered[ix] = True
    n_covered = int(np.count_nonzero(covered))
    paths: dict[str, None] = {}
    spaths: dict[str, None] = {}
    for piece in pieces:
        paths.update(dict.fromkeys(piece.numeric))
        spaths.update(dict.fromkeys(piece.strings))
    numeric: dict[str, NDArray[Any]] = {}
    for path in paths:
        parts = [
            (ix, p.numeric[path]) for ix, p in zip(index, pieces, strict=True) if path in p.numeric
        ]
        shapes = {a.shape[1:] for _, a in parts}
        dtypes = {a.dtype for _, a in parts}
        complete = sum(a.shape[0] for _, a in parts) == n_covered
        first = parts[0][0]
        if len(parts) == 1 and isinstance(first, slice) and first == slice(0, total) and complete:
            out: NDArray[Any] = parts[0][1]
        elif len(shapes) == 1 and len(dtypes) == 1 and complete:
            out = np.empty((total, *shapes.pop()), dtype=dtypes.pop())
            for ix, arr in parts:
                out[ix] = arr
        else:
            width = max((s[0] if s else 1) for s in shapes)
            out = np.full((total, width), np.nan, dtype=np.float64)
            for ix, arr in parts:
                flat = arr.reshape(arr.shape[0], -1).astype(np.float64)
                out[ix, : flat.shape[1]] = flat
        numeric[path] = out
    strings: dict[str, StringColumn] = {}
    for path in spaths:
        values: dict[str | tuple[str, ...], int] = {}
        codes = np.full(total, -1, dtype=np.int32)
        for ix, piece in zip(index, pieces, strict=True):
            code = values.setdefault(piece.strings.get(path, ""), len(values))
            codes[ix] = code
        if np.any(codes[covered] < 0):
            code = values.setdefault("", len(values))
            codes[codes < 0] = code
        strings[path] = StringColumn(tuple(values), codes)
    return numeric, strings, covered


# --------------------------------------------------------------------------- bag access


@dataclass(frozen=True)
class BagContents:
    """Tables read from a bag plus its metadata."""

    info: BagInfo
    tables: dict[str, TopicTable]


def _resolve_bag_path(path: Path) -> Path:
    """Accept a bag directory, a storage file, or a directory with one storage file."""
    if not path.exists():
        msg = f"bag not found: {path}"
        raise AnalysisError(msg)
    if path.is_dir() and not (path / "metadata.yaml").exists():
        files = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
        if len(files) == 1:
            return files[0]
        msg = f"{path} is not a rosbag2 directory (no metadata.yaml)"
        raise AnalysisError(msg)
    return path


def _storage_name(reader: Reader) -> str:
    storage = reader.storage
    if isinstance(storage, DirectoryReader):
        kinds = {type(s).__name__ for s in storage.storages}
        return "mcap" if kinds == {"McapReader"} else "sqlite3" if kinds else "unknown"
    return "mcap" if isinstance(storage, McapReader) else "sqlite3"


class _FastPathError(Exception):
    """An MCAP chunk did not parse as expected: read the bag the general way instead."""


_RECORD_LENGTH: Final = struct.Struct("<xQ")
_MESSAGE_OP: Final = 0x05
#: Message record: opcode u8, length u64, channel u16, sequence u32, log time u64,
#: publish time u64, then the data.
_MESSAGE_HEADER: Final = 1 + 8 + 2 + 4 + 8 + 8


def _gather(arr: NDArray[np.uint8], offsets: NDArray[np.int64], width: int) -> NDArray[np.uint8]:
    """Rows of `width` bytes starting at `offsets` (copied, without an index per byte)."""
    if width == 0:
        return np.empty((offsets.shape[0], 0), dtype=np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    rows: NDArray[np.uint8] = windows[offsets]
    return rows


def _mcap_chunk_messages(
    mcap: McapReader,
    channel_ids: Sequence[int],
) -> Iterator[tuple[int, NDArray[np.uint8], NDArray[np.int64]]]:
    """Yield (channel id, rows (n, length), log times) per chunk and message length.

    Reads the chunks of an indexed MCAP file the way rosbags' own reader does (offsets
    of its chunk index, its ``decompress`` with the CRC check), then walks the records of
    each chunk with one `struct` call per record and cuts the message data out with numpy:
    no Python object per message.

    Raises:
        _FastPathError: A chunk is malformed, or the file has no chunk index.
    """
    if not mcap.chunks or mcap.bio is None:
        raise _FastPathError
    wanted = set(channel_ids)
    bio = mcap.bio
    unpack = _RECORD_LENGTH.unpack_from
    for chunk in mcap.chunks:
        if chunk.channel_count and not any(chunk.channel_count.get(c, 0) for c in wanted):
            continue
        bio.seek(chunk.chunk_start_offset + 9 + 24)
        crc = int.from_bytes(bio.read(4), "little")
        bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
        data = decompress(
            bio.read(chunk.compressed_size), chunk.compression, chunk.uncompressed_size, crc
        )
        size = len(data)
        starts: list[int] = []
        add = starts.append
        pos = 0
        try:
            while pos < size:
                add(pos)
                pos += 9 + unpack(data, pos)[0]
        except struct.error:
            raise _FastPathError from None
        if pos != size or not starts:
            raise _FastPathError
        arr = np.frombuffer(data, dtype=np.uint8)
        start = np.asarray(starts, dtype=np.int64)
        start = start[arr[start] == _MESSAGE_OP]
        if start.size == 0:
            continue
        if int(start[-1]) + _MESSAGE_HEADER > size:
            raise _FastPathError
        length = _gather(arr, start + 1, 8).view("<u8")[:, 0].astype(np.int64) - 22
        channel = _gather(arr, start + 9, 2).view("<u2")[:, 0]
        log_time = _gather(arr, start + 15, 8).view("<u8")[:, 0].astype(np.int64)
        if np.any(length < 0):
            raise _FastPathError
        for cid in np.unique(channel).tolist():
            if cid not in wanted:
                continue
            sel = channel == cid
            lens = length[sel]
            offs = start[sel] + _MESSAGE_HEADER
            times = log_time[sel]
            for width in np.unique(lens).tolist():
                same = lens == width
                if same.all():
                    yield cid, _gather(arr, offs, width), times
                else:
                    yield cid, _gather(arr, offs[same], width), times[same]


def _mcap_storages(reader: Reader) -> list[McapReader]:
    """The MCAP storages whose chunks can be read directly (none if any cannot)."""
    storage = reader.storage
    if isinstance(storage, McapReader):
        found = [storage]
    elif (
        isinstance(storage, DirectoryReader)
        and storage.metadata.compression_mode != "message"
        and storage.storages
        and all(isinstance(s, McapReader) for s in storage.storages)
    ):
        found = [cast("McapReader", s) for s in storage.storages]
    else:
        return []
    ok = all(getattr(s, "chunks", None) and getattr(s, "bio", None) for s in found)
    return found if ok else []


MessageSource = tuple[Iterator[tuple[Connection, int, bytes]], dict[int, str]]


def _message_sources(reader: Reader, conns: Sequence[Connection]) -> list[MessageSource]:
    """Return iterators over the raw messages of `conns`, each with its id-to-topic map.

    An MCAP storage without per-message compression is scanned sequentially (arrival
    order is restored later by sorting); any other storage goes through
    ``Reader.messages``.
    """
    topics = {c.topic for c in conns}
    storage = reader.storage
    scannable: list[McapReader] = []
    if isinstance(storage, McapReader):
        scannable = [storage]
    elif (
        isinstance(storage, DirectoryReader)
        and storage.metadata.compression_mode != "message"
        and storage.storages
        and all(isinstance(s, McapReader) for s in storage.storages)
    ):
        scannable = [cast("McapReader", s) for s in storage.storages]
    if scannable and all(hasattr(s, "messages_scan") for s in scannable):
        sources: list[MessageSource] = []
        for mcap in scannable:
            selected = [c for c in mcap.connections if c.topic in topics]
            if selected:
                ids = {c.id: c.topic for c in selected}
                sources.append((mcap.messages_scan(selected), ids))
        return sources
    return [(reader.messages(connections=conns), {c.id: c.topic for c in conns})]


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
    except (ReaderError, SerdeError, OSError, apsw.Error) as exc:
        msg = f"cannot read bag {bag}: {exc}"
        raise AnalysisError(msg) from None
    finally:
        reader.close()


def _read_mcap_chunks(
    mcaps: Sequence[McapReader],
    accs: Mapping[str, _Accumulator],
    total: int,
    progress: ProgressCallback | None,
) -> int:
    """Read the wanted topics chunk by chunk; return the number of messages."""
    done = 0
    for mcap in mcaps:
        ids = {
            c.id: accs[c.topic]
            for c in mcap.connections
            if c.topic in accs and c.msgtype == accs[c.topic].msgtype
        }
        if not ids:
            continue
        for cid, rows, times in _mcap_chunk_messages(mcap, list(ids)):
            ids[cid].add_block(rows, times)
            done += rows.shape[0]
            if progress is not None:
                progress(done, total)
    return done


def _read_messages(
    reader: Reader,
    conns: Sequence[Connection],
    accs: Mapping[str, _Accumulator],
    total: int,
    progress: ProgressCallback | None,
) -> int:
    """Read the wanted topics message by message; return the number of messages."""
    done = 0
    sinks = {topic: (acc.raws.append, acc.stamps.append) for topic, acc in accs.items()}
    for source, ids in _message_sources(reader, conns) if conns else ():
        local = {cid: sinks[topic] for cid, topic in ids.items()}
        for conn, stamp, data in source:
            add_raw, add_stamp = local[conn.id]
            add_raw(data)
            add_stamp(stamp)
            done += 1
            if done % _PROGRESS_EVERY == 0:
                for item in accs.values():
                    if len(item.raws) >= CHUNK_MESSAGES:
                        item.flush()
                if progress is not None:
                    progress(done, total)
    return done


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
        stores[topic] = (msgtype, _store_for_connection(store, found[0]))
        conns.extend(found)
    total = sum(c.msgcount for c in conns)

    def fresh() -> dict[str, _Accumulator]:
        return {t: _Accumulator(t, mt, st) for t, (mt, st) in stores.items()}

    accs = fresh()
    done = -1
    mcaps = _mcap_storages(reader) if conns else []
    if mcaps:
        try:
            done = _read_mcap_chunks(mcaps, accs, total, progress)
        except _FastPathError:
            accs = fresh()
            done = -1
    if done < 0:
        done = _read_messages(reader, conns, accs, total, progress)
    if progress is not None:
        progress(done, max(total, done))
    tables = {topic: acc.table() for topic, acc in accs.items()}
    duration_s = reader.duration * 1e-9 if reader.message_count else 0.0
    info = BagInfo(
        path=str(bag),
        storage=_storage_name(reader),
        duration_s=float(duration_s),
        message_counts=counts,
        topic_types=types,
        dropped_messages={t: tab.dropped for t, tab in tables.items() if tab.dropped},
    )
    return BagContents(info, tables)


# --------------------------------------------------------------------------- exo series


def _joint_columns(
    table: TopicTable, name_path: str, fields: Sequence[str], order: Sequence[str] | None
) -> tuple[tuple[str, ...], list[NDArray[np.float64]]]:
    """Map per-message joint arrays (parallel to ``name``) onto one joint order.

    Args:
        table: Decoded topic.
        name_path: Path of the ``string[] name`` field.
        fields: Numeric array fields parallel to the names.
        order: Joint order to use; by default canonical joints first, then others.

    Returns:
        The joint names and one float array (n, joints) per field, NaN where absent.
    """
    names_col = table.strings[name_path]
    seen: list[str] = []
    for value in names_col.values:
        for name in (value,) if isinstance(value, str) else value:
            if name not in seen:
                seen.append(name)
    if order is None:
        first = [j for j in CANONICAL_JOINTS if j in seen]
        joints = tuple(first + [j for j in seen if j not in CANONICAL_JOINTS])
    else:
        joints = tuple(order)
    n = table.count
    outs = [np.full((n, len(joints)), np.nan, dtype=np.float64) for _ in fields]
    for code, value in enumerate(names_col.values):
        names = (value,) if isinstance(value, str) else value
        rows = np.flatnonzero(names_col.codes == code)
        if rows.size == 0:
            continue
        for col, name in enumerate(names):
            if name not in joints:
                continue
            dst = joints.index(name)
            for out, fname in zip(outs, fields, strict=True):
                src = table.numeric[fname]
                if src.ndim == 2 and col < src.shape[1]:
                    out[rows, dst] = src[rows, col]
    return joints, outs


def joint_states_from_table(table: TopicTable) -> JointStateSeries:
    """Build the joint-state series of a decoded ``sensor_msgs/msg/JointState`` topic."""
    joints, (pos, vel, eff) = _joint_columns(
        table, "name", ("position", "velocity", "effort"), None
    )
    return JointStateSeries(table.stamp_ns(), table.receive_ns, joints, pos, vel, eff)


def joint_reference_from_table(table: TopicTable) -> JointReferenceSeries:
    """Build the reference series of a decoded ``exo_msgs/msg/JointReference`` topic."""
    joints, (pos, vel, acc) = _joint_columns(
        table, "name", ("position", "velocity", "acceleration"), None
    )
    return JointReferenceSeries(table.stamp_ns(), table.receive_ns, joints, pos, vel, acc)


def torque_command_from_table(table: TopicTable) -> TorqueCommandSeries:
    """Build the command series of a decoded ``exo_msgs/msg/JointTorqueCommand`` topic."""
    joints, (eff, pd, grav, sat) = _joint_columns(
        table, "name", ("effort", "effort_pd", "effort_gravity", "saturated"), None
    )
    return TorqueCommandSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        state_stamp_ns=table.stamp_ns("state_stamp"),
        joint_names=joints,
        effort_nm=eff,
        effort_pd_nm=pd,
        effort_gravity_nm=grav,
        saturated=np.nan_to_num(sat, nan=0.0) > 0.5,
        status=table.numeric["status"].astype(np.uint8),
        status_names=table.constant_names("STATUS_") or dict(DEFAULT_STATUS_NAMES),
    )


def supervisor_from_table(table: TopicTable) -> SupervisorSeries:
    """Build the supervisor series of a decoded ``exo_msgs/msg/SupervisorState`` topic."""
    return SupervisorSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        mode=table.numeric["mode"].astype(np.uint8),
        segment_index=table.numeric["segment_index"].astype(np.int64),
        cycle=table.numeric["cycle"].astype(np.int64),
        blending=table.numeric["blending"].astype(np.bool_),
        scenario=table.strings["scenario"].as_str(),
        fault_reason=table.strings["fault_reason"].as_str(),
        mode_names=table.constant_names("MODE_") or {m.value: m.name for m in Mode},
    )


def gait_phase_from_table(table: TopicTable) -> dict[str, GaitPhaseSeries]:
    """Split a decoded ``exo_msgs/msg/GaitPhase`` topic by side."""
    sides = table.strings["side"]
    stamp = table.stamp_ns()
    out: dict[str, GaitPhaseSeries] = {}
    for code, value in enumerate(sides.values):
        side = value if isinstance(value, str) else ",".join(value)
        rows = np.flatnonzero(sides.codes == code)
        if rows.size == 0:
            continue
        out[side.strip().lower() or "unknown"] = GaitPhaseSeries(
            side=side.strip().lower() or "unknown",
            stamp_ns=stamp[rows],
            receive_ns=table.receive_ns[rows],
            phase=table.numeric["phase"][rows].astype(np.uint8),
            event=table.numeric["event"][rows].astype(np.uint8),
            total_force_n=table.floats("total_force")[rows],
        )
    return out


def cable_tensions_from_table(table: TopicTable) -> CableTensionSeries:
    """Build the tension series of a decoded ``exo_msgs/msg/CableTensions`` topic."""
    cables, (tension,) = _joint_columns(table, "cable_name", ("tension",), None)
    joints, (desired, achieved) = _joint_columns(
        table, "joint_name", ("torque_desired", "torque_achieved"), None
    )
    return CableTensionSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        cable_names=cables,
        tension_n=tension,
        tension_min_n=table.floats("tension_min"),
        tension_max_n=table.floats("tension_max"),
        joint_names=joints,
        torque_desired_nm=desired,
        torque_achieved_nm=achieved,
        residual_norm_nm=table.floats("residual_norm"),
        feasible=table.numeric["feasible"].astype(np.bool_),
    )


def footplate_from_table(table: TopicTable, side: str) -> FootplateSeries:
    """Build the footplate series of a decoded ``exo_msgs/msg/FootplateReading`` topic."""
    force = table.floats("force")
    return FootplateSeries(side, table.stamp_ns(), table.receive_ns, force.reshape(table.count, -1))


def diagnostics_from_table(table: TopicTable) -> DiagnosticSeries:
    """Flatten a deserialized ``diagnostic_msgs/msg/DiagnosticArray`` topic."""
    samples: list[DiagnosticSample] = []
    for msg, receive in zip(table.messages, table.receive_ns.tolist(), strict=True):
        header = getattr(msg, "header", None)
        stamp = getattr(header, "stamp", None)
        stamp_ns = int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))
        if stamp_ns == 0:
            stamp_ns = int(receive)
        for status in getattr(msg, "status", ()):
            level = getattr(status, "level", 0)
            level_int = level[0] if isinstance(level, bytes | bytearray) else int(level)
            samples.append(
                DiagnosticSample(
                    stamp_ns=stamp_ns,
                    name=str(getattr(status, "name", "")),
                    level=level_int,
                    message=str(getattr(status, "message", "")),
                    hardware_id=str(getattr(status, "hardware_id", "")),
                )
            )
    return DiagnosticSeries(tuple(samples))


_BUILDERS: Final[dict[str, Callable[[TopicTable], object]]] = {
    "joint_reference": joint_reference_from_table,
    "joint_torque_command": torque_command_from_table,
    "supervisor_state": supervisor_from_table,
    "cable_tensions": cable_tensions_from_table,
    "gait_phase": gait_phase_from_table,
    "diagnostics": diagnostics_from_table,
}


def resolve_topics(
    entries: Sequence[str] | None = None,
) -> tuple[dict[str, TopicSpec], list[str]]:
    """Apply ``--topics`` entries to `DEFAULT_TOPICS`.

    An entry is a topic name (or role) of `DEFAULT_TOPICS`, which selects it, or
    ``ROLE=/topic``, which reads that role from another topic (a namespaced robot, say)
    and selects it. Without any selecting entry every role is read; joint states always.

    Args:
        entries: The entries; None or empty reads every default topic.

    Returns:
        Role to spec for the topics to read, and the roles left out by the selection.

    Raises:
        AnalysisError: An unknown role or topic, or a malformed entry.
    """
    specs = {s.role: s for s in DEFAULT_TOPICS}
    selected: set[str] = set()
    for entry in entries or ():
        if "=" in entry:
            role, _, topic = (part.strip() for part in entry.partition("="))
            if role not in specs or not topic.startswith("/"):
                roles = ", ".join(specs)
                msg = f"bad --topics entry {entry!r}: expected ROLE=/topic, ROLE in {roles}"
                raise AnalysisError(msg)
            specs[role] = specs[role]._replace(topic=topic)
            selected.add(role)
            continue
        match = [s.role for s in DEFAULT_TOPICS if entry in (s.topic, s.role)]
        if not match:
            known = ", ".join(s.topic for s in DEFAULT_TOPICS)
            msg = f"unknown topic {entry!r} in --topics (known: {known})"
            raise AnalysisError(msg)
        selected.update(match)
    if not any("=" not in e for e in entries or ()):
        selected = set(specs)
    selected.add("joint_states")
    left_out = [r for r in specs if r not in selected]
    return {r: s for r, s in specs.items() if r in selected}, left_out


def load_exo_bag(
    path: Path | str,
    specs: Mapping[str, TopicSpec] | None = None,
    *,
    store: Typestore | None = None,
    progress: ProgressCallback | None = None,
    not_selected: Sequence[str] = (),
) -> ExoBagData:
    """Read an exoskeleton bag into typed series.

    Args:
        path: Bag directory, ``.mcap`` or ``.db3`` file.
        specs: Role to topic spec; by default `DEFAULT_TOPICS`.
        store: Typestore with exo_msgs (default `exo_typestore`).
        progress: Progress callback (read, expected).
        not_selected: Roles left out on purpose (reported as skipped).

    Returns:
        The series; roles that are absent are ``None`` and listed in ``absent``.

    Raises:
        AnalysisError: Bag missing or unreadable, or without ``/exo/joint_states``
            messages of type ``sensor_msgs/msg/JointState``.
    """
    specs = dict(specs) if specs is not None else {s.role: s for s in DEFAULT_TOPICS}
    if "joint_states" not in specs:
        msg = "the joint_states topic must be read"
        raise AnalysisError(msg)
    wanted = {s.topic: s.msgtype for s in specs.values()}
    contents = read_topics(path, wanted, store=store, progress=progress)
    info = contents.info
    absent: dict[str, str] = {r: "not selected (--topics)" for r in not_selected}
    tables: dict[str, TopicTable] = {}
    for role, spec in specs.items():
        have = info.topic_types.get(spec.topic)
        if have is None:
            absent[role] = f"topic {spec.topic} absent"
        elif have != spec.msgtype:
            absent[role] = f"topic {spec.topic} has type {have}, expected {spec.msgtype}"
        elif spec.topic not in contents.tables or contents.tables[spec.topic].count == 0:
            absent[role] = f"topic {spec.topic} has no decodable messages"
        else:
            tables[role] = contents.tables[spec.topic]
    js_spec = specs["joint_states"]
    if "joint_states" not in tables:
        listed = ", ".join(sorted(info.topic_types)) or "none"
        msg = f"bag {info.path} lacks {js_spec.topic}: {absent['joint_states']} (topics: {listed})"
        raise AnalysisError(msg)
    joint_states = joint_states_from_table(tables["joint_states"])
    built: dict[str, object] = {}
    for role, table in tables.items():
        if role in _BUILDERS:
            try:
                built[role] = _BUILDERS[role](table)
            except (KeyError, ValueError, IndexError) as exc:
                absent[role] = f"topic {specs[role].topic} could not be decoded: {exc}"
    footplates: dict[str, FootplateSeries] = {}
    for side in ("left", "right"):
        role = f"footplate_{side}"
        if role in tables:
            footplates[side] = footplate_from_table(tables[role], side)
    gait = built.get("gait_phase")
    return ExoBagData(
        info=info,
        t0_ns=int(joint_states.stamp_ns.min()),
        joint_states=joint_states,
        joint_reference=cast("JointReferenceSeries | None", built.get("joint_reference")),
        torque_command=cast("TorqueCommandSeries | None", built.get("joint_torque_command")),
        supervisor=cast("SupervisorSeries | None", built.get("supervisor_state")),
        cable_tensions=cast("CableTensionSeries | None", built.get("cable_tensions")),
        gait_phase=cast("dict[str, GaitPhaseSeries]", gait) if gait is not None else {},
        footplates=footplates,
        diagnostics=cast("DiagnosticSeries | None", built.get("diagnostics")),
        absent=absent,
        topics={r: s.topic for r, s in specs.items() if r in tables},
    )
