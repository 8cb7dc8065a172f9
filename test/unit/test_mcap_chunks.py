"""The MCAP chunk walker on files written by the mcap library itself.

rosbags writes uncompressed chunks without CRCs; the mcap library writes CRCs and
compresses with lz4 or zstd, as ``ros2 bag record`` may. The walker must hand over the
written messages exactly, refuse a damaged chunk or a count that disagrees with the
statistics, and `read_topics` must read such a file to the same table by either path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.typesys.store import Typestore

from exo_control.analysis import bag_topics
from exo_control.analysis.bag_topics import read_topics
from exo_control.analysis.mcap_chunks import ChunkError, chunk_messages, read_index
from exo_control.analysis.msg_types import exo_typestore
from exo_control.errors import AnalysisError

MSG_DIR = Path(__file__).resolve().parents[2] / "src" / "exo_msgs" / "msg"
JS = "sensor_msgs/msg/JointState"
TOPICS = {"/exo/joint_states": JS}


@pytest.fixture(scope="module")
def store() -> Typestore:
    return exo_typestore([MSG_DIR])


def joint_state(store: Typestore, i: int) -> bytes:
    t = store.types
    names = ["hip", "knee", "ankle"][: 1 + i % 3]  # three message lengths
    msg = t[JS](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=i // 1000, nanosec=i % 1000 * 1_000_000),
            frame_id="",
        ),
        name=names,
        position=np.arange(len(names)) + 0.5 * i,
        velocity=np.zeros(len(names)),
        effort=np.full(len(names), -1.0 * i),
    )
    return bytes(store.serialize_cdr(msg, JS))


def write_mcap(path: Path, store: Typestore, compression: CompressionType, n: int = 600) -> list:
    """A ros2-profile MCAP file of joint states and a topic that is not read."""
    written = []
    with path.open("wb") as f:
        w = McapWriter(f, chunk_size=2048, compression=compression)
        w.start(profile="ros2", library="test")
        js = w.register_schema(JS, "ros2msg", store.generate_msgdef(JS)[0].encode())
        other = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        js_ch = w.register_channel("/exo/joint_states", "cdr", js, {"offered_qos_profiles": ""})
        other_ch = w.register_channel("/other", "cdr", other, {"offered_qos_profiles": ""})
        for i in range(n):
            raw = joint_state(store, i)
            w.add_message(js_ch, 1_000_000 * i, raw, 1_000_000 * i)
            written.append((1_000_000 * i, raw))
            if i % 5 == 0:
                w.add_message(other_ch, 1_000_000 * i, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", 0)
        w.finish()
    return written


@pytest.mark.parametrize("compression", list(CompressionType), ids=lambda c: c.name.lower())
def test_walker_returns_the_written_messages(
    tmp_path: Path, store: Typestore, compression: CompressionType
) -> None:
    path = tmp_path / "bag.mcap"
    written = write_mcap(path, store, compression)
    got: list[tuple[int, bytes]] = []
    with path.open("rb") as bio:
        index = read_index(bio)
        assert len(index.chunks) > 10
        for block in chunk_messages(bio, index, TOPICS):
            assert block.topic == "/exo/joint_states"
            got += [
                (int(t), row.tobytes())
                for t, row in zip(block.log_time_ns, block.rows, strict=True)
            ]
    assert sorted(got) == written  # file order within a chunk is by length; sorted, equal


def test_damaged_chunk_and_wrong_counts_are_refused(tmp_path: Path, store: Typestore) -> None:
    path = tmp_path / "bag.mcap"
    write_mcap(path, store, CompressionType.NONE)
    with path.open("rb") as bio:
        index = read_index(bio)
        short = index._replace(message_counts={cid: 1 for cid in index.message_counts})
        with pytest.raises(ChunkError, match="statistics"):
            list(chunk_messages(bio, short, TOPICS))
    data = bytearray(path.read_bytes())
    data[index.chunks[3].chunk_start_offset + 200] ^= 0xFF  # inside the chunk's records
    path.write_bytes(bytes(data))
    with path.open("rb") as bio, pytest.raises(ChunkError, match="CRC"):
        list(chunk_messages(bio, read_index(bio), TOPICS))
    path.write_bytes(bytes(data[: index.chunks[-1].chunk_start_offset]))  # no summary
    with path.open("rb") as bio, pytest.raises(ChunkError):
        read_index(bio)


@pytest.mark.parametrize("compression", [CompressionType.LZ4, CompressionType.ZSTD])
def test_read_topics_is_the_same_by_either_path(
    tmp_path: Path, store: Typestore, compression: CompressionType, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "bag.mcap"
    written = write_mcap(path, store, compression)
    fast = read_topics(path, TOPICS, store=store).tables["/exo/joint_states"]

    def refuse(*args: object, **kwargs: object) -> object:
        raise ChunkError("refused")

    monkeypatch.setattr(bag_topics, "read_index", refuse)
    slow = read_topics(path, TOPICS, store=store).tables["/exo/joint_states"]
    assert fast.count == slow.count == len(written) and fast.dropped == 0
    np.testing.assert_array_equal(fast.receive_ns, [t for t, _ in written])
    np.testing.assert_array_equal(fast.receive_ns, slow.receive_ns)
    assert fast.numeric.keys() == slow.numeric.keys()
    for key, col in fast.numeric.items():
        np.testing.assert_array_equal(col, slow.numeric[key], err_msg=key)
    assert fast.strings["name"].as_str() == slow.strings["name"].as_str()
    path.write_bytes(path.read_bytes()[:1000])  # torn: rosbags cannot open it either
    with pytest.raises(AnalysisError, match="cannot read bag"):
        read_topics(path, TOPICS, store=store)
