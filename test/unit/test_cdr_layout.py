"""The bulk CDR decode against rosbags' deserialize_cdr, on generated messages.

The oracle is rosbags itself: messages of every flat type the analysis reads (and one
type with every primitive as scalar, fixed array and sequence) are generated with
hypothesis, serialized by rosbags in either byte order, decoded in bulk by
`TopicAccumulator` (one by one as the general path hands them over, and as row blocks
per length as the MCAP chunk walker does), and every field of every row must equal what
``deserialize_cdr`` gives for that message.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.store import Typestore

from exo_control.analysis.cdr_layout import DTYPE_CODES, is_flat
from exo_control.analysis.msg_types import exo_typestore
from exo_control.analysis.topic_table import TopicAccumulator, TopicTable

MSG_DIR = Path(__file__).resolve().parents[2] / "src" / "exo_msgs" / "msg"
PRIMITIVES = "test_msgs/msg/AllPrimitives"
#: The flat types of the graph's topics, and one with every primitive type.
FLAT_TYPES = (
    "sensor_msgs/msg/JointState",
    "exo_msgs/msg/JointReference",
    "exo_msgs/msg/JointTorqueCommand",
    "exo_msgs/msg/SupervisorState",
    "exo_msgs/msg/CableTensions",
    "exo_msgs/msg/FootplateReading",
    "exo_msgs/msg/GaitPhase",
    PRIMITIVES,
)
#: A few names that recur (so layouts are shared between messages), or any text.
TEXT = st.one_of(
    st.sampled_from(["", "hip", "knee", "ankle", "gelenk_ä"]),
    st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=6),
)
INT_BOUNDS = {
    code: (int(np.iinfo(code).min), int(np.iinfo(code).max))
    for code in ("i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8")
}


@pytest.fixture(scope="module")
def store() -> Typestore:
    ts = exo_typestore([MSG_DIR])
    names = [n for n in DTYPE_CODES if n not in ("byte", "char")]  # the msg parser's aliases
    lines = [f"{n} s_{n}\n{n}[2] a_{n}\n{n}[] q_{n}" for n in names]
    ts.register(get_types_from_msg("\n".join(lines) + "\nstring[2] a_string", PRIMITIVES))
    return ts


def scalar(basename: str) -> st.SearchStrategy[Any]:
    """Values of one primitive field as rosbags' message classes take them."""
    code = DTYPE_CODES[basename]
    if code == "?":
        return st.booleans()
    if code in ("f4", "f8"):
        return st.floats(width=32 if code == "f4" else 64)
    lo, hi = INT_BOUNDS[code]
    return st.integers(lo, hi)


def field_value(store: Typestore, desc: Any) -> st.SearchStrategy[Any]:
    """A strategy for one field described as in ``Typestore.fielddefs``."""
    node, arg = desc
    if node == Nodetype.NAME:
        return message(store, arg)
    if node == Nodetype.BASE:
        return TEXT if arg[0] == "string" else scalar(arg[0])
    sub, length = arg
    size: st.SearchStrategy[int] = (
        st.just(int(length)) if node == Nodetype.ARRAY else st.integers(0, 4)
    )
    basename = sub[1][0]
    if basename == "string":
        return size.flatmap(lambda n: st.lists(TEXT, min_size=n, max_size=n))
    code = DTYPE_CODES[basename]
    elements = scalar(basename)
    return size.flatmap(lambda n: hnp.arrays(np.dtype(code), n, elements=elements))


def message(store: Typestore, msgtype: str) -> st.SearchStrategy[Any]:
    """A strategy for messages of `msgtype` (a rosbags message object)."""
    fields = store.fielddefs[msgtype][1]
    return st.builds(
        store.types[msgtype], **{name: field_value(store, desc) for name, desc in fields}
    )


def leaves(store: Typestore, msg: Any, prefix: str = "") -> dict[str, Any]:
    """Dotted path to value of every non-message field of a rosbags message."""
    constants = {name for name, _, _ in store.fielddefs[msg.__msgtype__][0]}
    out: dict[str, Any] = {}
    for f in dataclasses.fields(msg):
        if f.name in constants or f.name == "__msgtype__":
            continue
        value = getattr(msg, f.name)
        if dataclasses.is_dataclass(value):
            out.update(leaves(store, value, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = value
    return out


def decode(store: Typestore, msgtype: str, raws: list[bytes], *, blocks: bool) -> TopicTable:
    """Decode `raws` (receive times 0, 1, ...) the way one of the read paths feeds them."""
    acc = TopicAccumulator("/t", msgtype, store)
    if not blocks:
        acc.raws.extend(raws)
        acc.stamps.extend(range(len(raws)))
        return acc.table()
    for size in sorted({len(r) for r in raws}):
        idx = [i for i, r in enumerate(raws) if len(r) == size]
        rows = np.frombuffer(b"".join(raws[i] for i in idx), dtype=np.uint8).reshape(-1, size)
        acc.add_block(rows, np.asarray(idx, dtype=np.int64))
    return acc.table()


def check_row(table: TopicTable, row: int, ref: dict[str, Any]) -> None:
    """Row `row` of `table` holds exactly the fields `ref` of one deserialized message."""
    assert set(table.numeric) | set(table.strings) == set(ref)
    for path, want in ref.items():
        if path in table.strings:
            got = table.strings[path].row(row)
            assert got == (want if isinstance(want, str) else tuple(want)), path
            continue
        col = table.numeric[path]
        got = np.asarray(col[row])
        want_arr = np.asarray(want)
        if want_arr.ndim == 0:
            np.testing.assert_array_equal(got, want_arr.astype(col.dtype), err_msg=path)
            continue
        k = want_arr.shape[0]
        np.testing.assert_array_equal(got[:k], want_arr.astype(col.dtype), err_msg=path)
        if got.shape[0] > k:  # a sequence shorter than the longest: NaN padding
            assert np.isnan(got[k:]).all(), path


@pytest.mark.parametrize("msgtype", FLAT_TYPES)
def test_every_graph_type_is_flat(store: Typestore, msgtype: str) -> None:
    assert is_flat(store.fielddefs, msgtype)


@pytest.mark.parametrize("msgtype", FLAT_TYPES)
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_bulk_decode_equals_deserialize_cdr(
    store: Typestore, msgtype: str, data: st.DataObject
) -> None:
    msgs = data.draw(st.lists(message(store, msgtype), min_size=1, max_size=12), "msgs")
    little = data.draw(st.lists(st.booleans(), min_size=len(msgs), max_size=len(msgs)))
    raws = [
        bytes(store.serialize_cdr(m, msgtype, little_endian=le))
        for m, le in zip(msgs, little, strict=True)
    ]
    refs = [leaves(store, store.deserialize_cdr(raw, msgtype)) for raw in raws]
    for blocks in (False, True):
        table = decode(store, msgtype, raws, blocks=blocks)
        assert table.count == len(raws) and table.dropped == 0
        np.testing.assert_array_equal(table.receive_ns, np.arange(len(raws)))
        for row, ref in enumerate(refs):
            check_row(table, row, ref)
