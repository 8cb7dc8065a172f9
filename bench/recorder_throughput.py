"""Can the bag recorder keep up with the 1 kHz loop? Prints figures, asserts nothing.

A publisher process (this script with ``--role publisher``) sends JointState,
JointReference and JointTorqueCommand (and /clock with ``--clock``) at ``--rate-hz``
for ``--duration`` seconds (default 600) with the loop's QoS, each message stamped
with the tick's simulated time; the real ``bag_recorder`` executable records them. At
the end the publisher waits until the recorder has acknowledged every sample, the
recorder is stopped with SIGINT once its bag stops growing, and the script prints per
topic: published, received by the recorder (its recording_summary.yaml), in the bag,
the loss, the stamp gaps the recorder suspected, the middleware-reported losses, and
the CPU time of both processes.

    source ros_ws/env.sh
    ROS_DOMAIN_ID=217 python bench/recorder_throughput.py --duration 60 [--clock]
        [--rate-hz 1000] [--storage mcap|sqlite3] [--flush-period-s 1.0]
        [--executor single|events] [--qos-depth N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "exo_control"))

import yaml  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402

from exo_control.bringup import dds_env  # noqa: E402
from exo_control.bringup.process_group import NodeSpec, ProcessGroup, wait_until  # noqa: E402
from exo_control.recording.recorder import SUMMARY_FILE  # noqa: E402

TOPICS = {
    "/exo/joint_states": "sensor_msgs/msg/JointState",
    "/exo/joint_reference": "exo_msgs/msg/JointReference",
    "/exo/joint_torque_command": "exo_msgs/msg/JointTorqueCommand",
}
CLOCK = {"/clock": "rosgraph_msgs/msg/Clock"}
RESULT_TAG = "RESULT "


# --- publisher process -----------------------------------------------------------------


def run_publisher(args: argparse.Namespace) -> int:
    """Publish the loop's topics at the rate for the duration; print a RESULT line."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from exo_core.ros.util import LOOP_QOS, to_stamp
    from exo_msgs.msg import JointReference, JointTorqueCommand

    rclpy.init(args=[])
    node = rclpy.create_node("throughput_publisher")
    names = ["hip", "knee", "ankle"]
    three = [0.1, -0.2, 0.3]
    state = JointState(name=names, position=three, velocity=three, effort=three)
    ref = JointReference(name=names, position=three, velocity=three, acceleration=three)
    cmd = JointTorqueCommand(
        name=names, effort=three, effort_pd=three, effort_gravity=three, saturated=[False] * 3
    )
    clock = Clock()
    msgs: dict[str, Any] = {
        "/exo/joint_states": state,
        "/exo/joint_reference": ref,
        "/exo/joint_torque_command": cmd,
    }
    if args.clock:
        msgs["/clock"] = clock
    qos = QoSProfile(
        history=LOOP_QOS.history,
        depth=args.qos_depth or LOOP_QOS.depth,
        reliability=LOOP_QOS.reliability,
    )
    pubs = {t: node.create_publisher(type(m), t, qos) for t, m in msgs.items()}
    deadline = time.monotonic() + 60.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            print("publisher: no recorder subscribed within 60 s", file=sys.stderr)
            return 2
        time.sleep(0.05)
    period_s = 1.0 / args.rate_hz
    ticks = round(args.duration * args.rate_hz)
    published = dict.fromkeys(pubs, 0)
    late_ticks = 0
    max_late_s = 0.0
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    start = time.monotonic()
    sim_t0_ns = 1_000 * 1_000_000_000
    period_ns = round(period_s * 1e9)
    for k in range(ticks):
        due = start + k * period_s
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        else:
            late = now - due
            max_late_s = max(max_late_s, late)
            late_ticks += late > period_s
        stamp = to_stamp(sim_t0_ns + k * period_ns)
        state.header.stamp = stamp
        ref.header.stamp = stamp
        cmd.header.stamp = stamp
        cmd.state_stamp = stamp
        clock.clock = stamp
        for topic, pub in pubs.items():
            pub.publish(msgs[topic])
            published[topic] += 1
    wall_s = time.monotonic() - start
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    acked = {t: bool(p.wait_for_all_acked(Duration(seconds=30))) for t, p in pubs.items()}
    result = {
        "published": published,
        "acked": acked,
        "wall_s": wall_s,
        "late_ticks": late_ticks,
        "max_late_ms": max_late_s * 1e3,
        "cpu_s": (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime),
    }
    print(RESULT_TAG + json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --- driver ----------------------------------------------------------------------------


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a process so far, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _bag_size(bag: Path) -> int:
    return sum(f.stat().st_size for f in bag.glob("*") if f.is_file())


def run(args: argparse.Namespace) -> int:
    """Start the recorder and the publisher, wait for the end, print the figures."""
    domain = args.domain_id if args.domain_id is not None else os.environ.get("ROS_DOMAIN_ID")
    if domain is None:
        print("set ROS_DOMAIN_ID or --domain-id", file=sys.stderr)
        return 2
    env = dds_env.dds_environment("loopback", int(domain))
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="exo_rec_bench_"))
    bag = workdir / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    topics = {**TOPICS, **(CLOCK if args.clock else {})}
    spec = NodeSpec(
        "bag_recorder",
        "exo_control",
        "bag_recorder",
        parameters={
            "output": str(bag),
            "topics": "[" + ",".join(topics) + "]",
            "storage": args.storage,
            "flush_period_s": str(args.flush_period_s),
            "executor": args.executor,
        },
    )
    print(
        f"recorder_throughput: {len(topics)} topics at {args.rate_hz:g} Hz for "
        f"{args.duration:g} s, storage {args.storage}, recorder executor {args.executor}, "
        f"publisher depth {args.qos_depth or 'LOOP_QOS'}, bag {bag}",
        flush=True,
    )
    with ProcessGroup(env, log_dir=workdir / "logs", sink=sys.stdout) as group:
        proc = group.start(spec)
        cmd = [sys.executable, __file__, "--role", "publisher", "--duration", str(args.duration)]
        cmd += ["--rate-hz", str(args.rate_hz), "--qos-depth", str(args.qos_depth)]
        cmd += ["--clock"] if args.clock else []
        cpu_rec0 = _cpu_s(proc.popen.pid)
        t0 = time.monotonic()
        out = subprocess.run(
            cmd, env=env, capture_output=True, text=True, timeout=args.duration + 300
        )
        if out.returncode != 0:
            print(f"publisher failed ({out.returncode}):\n{out.stderr}", file=sys.stderr)
            return 1
        line = next(x for x in out.stdout.splitlines() if x.startswith(RESULT_TAG))
        pub = json.loads(line[len(RESULT_TAG) :])
        # The recorder is done when its bag stops growing over two flush periods.
        sizes = [_bag_size(bag)]

        def settled() -> bool:
            time.sleep(max(args.flush_period_s, 0.5))
            sizes.append(_bag_size(bag))
            return len(sizes) >= 3 and sizes[-1] == sizes[-2] == sizes[-3]

        wait_until(settled, 120.0, "the bag to stop growing", check=group.check_alive)
        cpu_rec = _cpu_s(proc.popen.pid) - cpu_rec0
        wall = time.monotonic() - t0
        codes = group.stop()
    summary = yaml.safe_load((bag / SUMMARY_FILE).read_text())
    with Reader(bag) as reader:
        in_bag = {c.topic: c.msgcount for c in reader.connections}
    print(
        f"publisher: {pub['wall_s']:.1f} s, {pub['late_ticks']} ticks late by > 1 period "
        f"(worst {pub['max_late_ms']:.1f} ms), CPU {pub['cpu_s']:.1f} s "
        f"({100 * pub['cpu_s'] / pub['wall_s']:.0f}% of a core); all acked: "
        f"{all(pub['acked'].values())}"
    )
    print(
        f"recorder: CPU {cpu_rec:.1f} s over {wall:.1f} s ({100 * cpu_rec / wall:.0f}% of a "
        f"core), exit {codes.get('bag_recorder')}, bag {_bag_size(bag) / 1e6:.1f} MB"
    )
    print(
        f"{'topic':<28} {'published':>10} {'received':>10} {'in bag':>10} {'lost':>7} "
        f"{'loss %':>8} {'gaps':>6} {'mw lost':>8}"
    )
    total_pub = total_rec = 0
    for topic in topics:
        n_pub = int(pub["published"][topic])
        stats = summary["topics"].get(topic, {})
        n_rec = int(stats.get("received", 0))
        gaps = (stats.get("stamps") or {}).get("suspected_drops")
        total_pub += n_pub
        total_rec += n_rec
        print(
            f"{topic:<28} {n_pub:>10} {n_rec:>10} {in_bag.get(topic, 0):>10} "
            f"{n_pub - n_rec:>7} {100 * (n_pub - n_rec) / max(n_pub, 1):>8.3f} "
            f"{gaps if gaps is not None else '-':>6} "
            f"{stats.get('lost_reported_by_middleware', 0):>8}"
        )
    print(
        f"{'total':<28} {total_pub:>10} {total_rec:>10} {'':>10} {total_pub - total_rec:>7} "
        f"{100 * (total_pub - total_rec) / max(total_pub, 1):>8.3f}"
    )
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of publishing")
    parser.add_argument("--rate-hz", type=float, default=1000.0, help="ticks per second")
    parser.add_argument("--clock", action="store_true", help="publish /clock at the rate too")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    parser.add_argument("--flush-period-s", type=float, default=1.0)
    parser.add_argument(
        "--executor", choices=["single", "events"], default="single", help="recorder's executor"
    )
    parser.add_argument(
        "--qos-depth", type=int, default=0, help="publishers' history depth (0: LOOP_QOS's)"
    )
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID)")
    parser.add_argument("--keep", help="keep the bag and logs in this directory")
    parser.add_argument(
        "--role", choices=["driver", "publisher"], default="driver", help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.role == "publisher":
        return run_publisher(args)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
