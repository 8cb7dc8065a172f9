"""CDR layouts: where each numeric field of a flat ROS 2 message sits, for bulk decoding.

A message type without messages nested in arrays or sequences (`is_flat`) has, for one
sample message, a *layout* (`build_layout`): the byte offset, dtype and shape of every
numeric field, the values of its strings, and the bytes that fix all of these (the
encapsulation header, every sequence and string length, every string's contents).

Invariants:

* Offsets count from the start of the raw message, the 4-byte encapsulation header
  included; alignment is relative to the end of that header (plain CDR, XCDR1), in the
  byte order the header names (big or little endian).
* A layout describes exactly the messages of its `MessageLayout.size` whose bytes at
  `MessageLayout.fixed_index` equal `MessageLayout.fixed_bytes` (`MessageLayout.matches`):
  viewing such rows through `MessageLayout.record` gives the values rosbags'
  ``deserialize_cdr`` gives.
* A message that runs short of its fields, has a bad encapsulation or string, or ends
  more than `MAX_TRAILING_BYTES` after its last field raises `LayoutError`; nothing is
  guessed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final, NamedTuple

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from exo_control.errors import AnalysisError

#: Trailing bytes tolerated after the last field (rclpy may pad beyond the CDR size).
MAX_TRAILING_BYTES: Final = 8

#: ROS 2 primitive type to numpy dtype code (byte order added per message).
DTYPE_CODES: Final[dict[str, str]] = {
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
        code = DTYPE_CODES.get(basename)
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
            if sub[0] != Nodetype.BASE or (sub[1][0] not in DTYPE_CODES and sub[1][0] != "string"):
                return False
        elif desc[0] == Nodetype.BASE and (
            desc[1][0] not in DTYPE_CODES and desc[1][0] != "string"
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
