"""Throughput of the bag analysis on a long synthetic run. Prints figures, asserts nothing.

Writes a bag of joint_states, joint_reference and joint_torque_command at 1 kHz (10
minutes by default: 600k messages per topic) into a temporary directory, then times the
analysis stage by stage, exactly as ``analyze`` runs it: best of ``--repeat`` runs, with
the CPU time beside the wall time (other processes on the machine inflate the latter).
The messages are built as raw CDR rows with numpy from one template each (serializing
1.8M message objects would take longer than the analysis); a sample of them is checked
against rosbags' deserializer first.

    python bench/analysis_throughput.py [--minutes 10] [--storage mcap|sqlite3|both]
                                        [--no-plots] [--keep DIR] [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "exo_control"))

from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys.store import Typestore  # noqa: E402

from exo_control.analysis.bag_reader import build_layout, exo_typestore  # noqa: E402
from exo_control.analysis.cli import run_analysis  # noqa: E402

JOINTS = ["hip", "knee", "ankle"]
STEP_S = 3.0
TARGETS_DEG = np.array([[20.0, -40.0, 10.0], [-10.0, -5.0, -5.0]])
TAU_S = 0.15
KP = np.array([80.0, 80.0, 50.0])
GRAVITY_NM = np.array([1.4, -0.9, 0.1])


def _template(store: Typestore, msgtype: str, **fields: Any) -> bytes:
    """Serialize one message of `msgtype` with zeroed stamps and three joints."""
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="")
    msg = types[msgtype](header=header, **fields)
    return bytes(store.serialize_cdr(msg, msgtype))


def _put(rows: np.ndarray, offset: int, values: np.ndarray, dtype: str) -> None:
    """Write `values` (n, k) as `dtype` at byte `offset` of every row."""
    raw = np.ascontiguousarray(values, dtype=dtype).view(np.uint8)
    rows[:, offset : offset + raw.shape[1]] = raw.reshape(rows.shape[0], -1)


def _rows(
    store: Typestore, msgtype: str, template: bytes, n: int, fields: dict[str, Any]
) -> np.ndarray:
    layout = build_layout(store, msgtype, template)
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (n, 1))
    for path, values in fields.items():
        leaf = layout.leaf(path)
        arr = np.asarray(values)
        _put(rows, leaf.offset, arr.reshape(n, -1), f"<{leaf.code}" if leaf.code != "?" else "?")
    return rows


def signals(n: int) -> dict[str, np.ndarray]:
    """Step test: targets alternate every 3 s, joints follow with a first-order lag."""
    t = np.arange(n) * 1e-3
    seg = (t // STEP_S).astype(np.int64)
    target = np.radians(TARGETS_DEG[seg % 2])
    q = np.empty((n, 3))
    q0 = np.zeros(3)
    per = int(STEP_S * 1000)
    for k in range(math.ceil(n / per)):
        a, b = k * per, min((k + 1) * per, n)
        ts = t[a:b] - t[a]
        q[a:b] = target[a] + (q0 - target[a]) * np.exp(-ts / TAU_S)[:, None]
        q0 = q[b - 1]
    qd = np.gradient(q, 1e-3, axis=0)
    pd = KP * (target - q)
    return {"t": t, "q": q, "qd": qd, "ref": target, "pd": pd}


def write_bag(path: Path, storage: StoragePlugin, store: Typestore, minutes: float) -> int:
    """Write the synthetic bag; return the number of messages."""
    n = int(minutes * 60_000)
    sig = signals(n)
    stamps = 1_000_000_000 * 100 + np.arange(n, dtype=np.int64) * 1_000_000
    sec, nsec = (stamps // 1_000_000_000).astype("<i4"), (stamps % 1_000_000_000).astype("<u4")
    three = {"name": JOINTS, "position": np.zeros(3), "velocity": np.zeros(3)}
    js_t = _template(store, "sensor_msgs/msg/JointState", **three, effort=np.zeros(3))
    ref_t = _template(store, "exo_msgs/msg/JointReference", **three, acceleration=np.zeros(3))
    cmd_t = _template(
        store,
        "exo_msgs/msg/JointTorqueCommand",
        state_stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        name=JOINTS,
        effort=np.zeros(3),
        effort_pd=np.zeros(3),
        effort_gravity=np.zeros(3),
        saturated=np.zeros(3, dtype=bool),
        status=0,
        **{f: np.zeros(3) for f in ("position", "velocity", "stiffness", "damping")},
        effort_feedforward=np.zeros(3),
        effort_limit=np.zeros(3),
    )
    stamp = {"header.stamp.sec": sec, "header.stamp.nanosec": nsec}
    effort = sig["pd"] + GRAVITY_NM
    topics = [
        (
            "/exo/joint_reference",
            "exo_msgs/msg/JointReference",
            100_000,
            _rows(
                store, "exo_msgs/msg/JointReference", ref_t, n, {**stamp, "position": sig["ref"]}
            ),
        ),
        (
            "/exo/joint_states",
            "sensor_msgs/msg/JointState",
            200_000,
            _rows(
                store,
                "sensor_msgs/msg/JointState",
                js_t,
                n,
                {**stamp, "position": sig["q"], "velocity": sig["qd"], "effort": effort},
            ),
        ),
        (
            "/exo/joint_torque_command",
            "exo_msgs/msg/JointTorqueCommand",
            450_000,
            _rows(
                store,
                "exo_msgs/msg/JointTorqueCommand",
                cmd_t,
                n,
                {
                    **stamp,
                    "state_stamp.sec": sec,
                    "state_stamp.nanosec": nsec,
                    "effort": effort,
                    "effort_pd": sig["pd"],
                    "effort_gravity": np.tile(GRAVITY_NM, (n, 1)),
                },
            ),
        ),
    ]
    for _, msgtype, _, rows in topics:  # the raw rows decode with rosbags itself
        for i in (0, n // 2, n - 1):
            store.deserialize_cdr(rows[i].tobytes(), msgtype)
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conns = [writer.add_connection(t, mt, typestore=store) for t, mt, _, _ in topics]
        blobs = [rows.tobytes() for _, _, _, rows in topics]
        sizes = [rows.shape[1] for _, _, _, rows in topics]
        lat = [d for _, _, d, _ in topics]
        for i, ts in enumerate(stamps.tolist()):
            for conn, blob, size, delay in zip(conns, blobs, sizes, lat, strict=True):
                writer.write(conn, ts + delay, blob[i * size : (i + 1) * size])
    return 3 * n


def deserialize_baseline(path: Path, store: Typestore, count: int = 100_000) -> float:
    """Messages per second of rosbags' per-message deserialize_cdr (for comparison)."""
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == "/exo/joint_states"]
        t0 = time.perf_counter()
        done = 0
        for conn, _, raw in reader.messages(connections=conns):
            store.deserialize_cdr(raw, conn.msgtype)
            done += 1
            if done >= count:
                break
        return done / (time.perf_counter() - t0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--storage", choices=("mcap", "sqlite3", "both"), default="mcap")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--keep", type=Path, default=None, help="keep the bags in DIR")
    parser.add_argument("--repeat", type=int, default=3, help="analyses per bag; best is shown")
    args = parser.parse_args()
    os.environ.pop("AMENT_PREFIX_PATH", None)  # use this tree's exo_msgs
    store = exo_typestore([ROOT / "src" / "exo_msgs" / "msg"])
    plugins = {"mcap": [StoragePlugin.MCAP], "sqlite3": [StoragePlugin.SQLITE3]}.get(
        args.storage, [StoragePlugin.MCAP, StoragePlugin.SQLITE3]
    )
    base = Path(tempfile.mkdtemp(prefix="exo_bench_")) if args.keep is None else args.keep
    base.mkdir(parents=True, exist_ok=True)
    print(f"cpu count {os.cpu_count()}, python {sys.version.split()[0]}, numpy {np.__version__}")
    try:
        for plugin in plugins:
            name = plugin.name.lower()
            bag = base / f"bench_{name}"
            if bag.exists():
                shutil.rmtree(bag)
            t0 = time.perf_counter()
            messages = write_bag(bag, plugin, store, args.minutes)
            write_s = time.perf_counter() - t0
            size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
            print(
                f"\n[{name}] {args.minutes:g} min at 1 kHz: {messages} messages, "
                f"{size_mb:.0f} MB, written in {write_s:.1f} s"
            )
            runs = []
            for _ in range(max(args.repeat, 1)):
                cpu0 = time.process_time()
                run = run_analysis(bag, base / f"report_{name}", plots=not args.no_plots)
                runs.append((run.seconds["total_s"], time.process_time() - cpu0, run))
            walls = ", ".join(f"{w:.2f}" for w, _, _ in runs)
            total_s, cpu_s, run = min(runs, key=lambda r: r[0])
            s = run.seconds
            print(f"[{name}] analysis wall times over {len(runs)} runs: {walls} s; best run:")
            print(
                f"[{name}]   read+decode {s['read_s']:.2f} s ({messages / s['read_s']:,.0f} msg/s)"
            )
            print(f"[{name}]   metrics     {s['metrics_s']:.2f} s")
            print(f"[{name}]   plots       {s['plots_s']:.2f} s")
            print(f"[{name}]   report      {s['report_s']:.2f} s")
            print(
                f"[{name}]   total       {total_s:.2f} s wall, {cpu_s:.2f} s CPU "
                f"({messages / total_s:,.0f} msg/s)"
            )
            rate = deserialize_baseline(bag, store)
            print(
                f"[{name}] for comparison, deserialize_cdr per message: {rate:,.0f} msg/s "
                f"(would need {messages / rate:.1f} s for the decode alone)"
            )
            tracking, segments = run.metrics.tracking, run.metrics.segments
            hip = tracking.joints["hip"].rms_error_deg if tracking is not None else None
            if segments is None or hip is None:
                print(f"[{name}] sanity: FAILED, no tracking of the hip")
            else:
                print(f"[{name}] sanity: {segments.count} segments, hip RMS {hip:.3f} deg")
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
