"""Topic tables: one topic's raw CDR messages gathered and decoded into numpy columns.

`TopicAccumulator` takes a topic's messages as they are read, either one by one
(``raws`` / ``stamps``, appended by the read loop) or as row blocks of one message length
(`TopicAccumulator.add_block`, from the MCAP chunk walker), and decodes them every
`CHUNK_MESSAGES` messages: a flat type through its `cdr_layout` layouts, one structured
numpy view per layout; any other type with rosbags' ``deserialize_cdr``, message by
message. `TopicAccumulator.table` assembles the result.

Invariants:

* Row ``i`` of every column of a `TopicTable` is the same message; rows are in receive
  (bag timestamp) order, ties in the order the messages were read (stable sort).
* A message that does not decode is left out of every column and counted in
  `TopicTable.dropped`; it is never filled in.
* A sequence field whose length varies between messages is float64 padded with NaN.
* At most `CHUNK_MESSAGES` raw messages per topic are held before decoding.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, NamedTuple, cast

import numpy as np
from numpy.typing import NDArray
from rosbags.serde import SerdeError
from rosbags.typesys.store import Typestore

from exo_control.analysis.cdr_layout import LayoutError, MessageLayout, build_layout, is_flat

#: Messages gathered per topic before they are decoded (bounds the raw-bytes memory).
CHUNK_MESSAGES: Final = 131_072
#: Layouts remembered per topic; a topic with more distinct layouts still decodes.
MAX_LAYOUTS: Final = 32
#: New layouts tolerated per chunk before the rest of the chunk goes message by message.
MAX_NEW_LAYOUTS_PER_CHUNK: Final = 64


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


class TopicAccumulator:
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
