"""Does the recording of the whole graph hold everything? Prints figures, asserts nothing.

Brings the graph up with the bringup (recorder first, start gate, end-of-run settle:
docs/RECORDING.md), holds the leg (HOLD) for ``--duration`` seconds of wall time in
real time (or lockstep), optionally with ``--load N`` busy-looping processes competing
for the cores, then prints per topic what the publishers say they sent
(``~/topic_status``), what the recorder received, what the bag holds, the first
sequence number, the messages missing by sequence number and those the middleware
reported lost, the recording's verdict (the line the bringup would fail with), and the
CPU time of every process.

    source ros_ws/env.sh
    python bench/recording_integrity.py --duration 600                 # quiet machine
    python bench/recording_integrity.py --duration 60 --load 2         # both cores loaded
    python bench/recording_integrity.py --duration 60 --load 4 --stall 8
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "exo_control"))

import yaml  # noqa: E402

from exo_control.bringup.process_group import wait_until  # noqa: E402
from exo_control.bringup.run import Bringup, RunOptions  # noqa: E402
from exo_control.recording.recorder import SUMMARY_FILE  # noqa: E402
from exo_core.interfaces import Mode  # noqa: E402

#: A process that keeps one core busy (pure Python, no I/O), at normal priority.
BURNER = "import time\nwhile True:\n    pass\n"


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=600.0, help="wall time held, s")
    parser.add_argument("--control-mode", choices=("realtime", "lockstep"), default="realtime")
    parser.add_argument("--load", type=int, default=0, help="busy-looping processes meanwhile")
    parser.add_argument(
        "--stall", type=float, default=0.0, help="SIGSTOP the recorder this long mid-run, s"
    )
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: a free one)")
    parser.add_argument("--keep", type=Path, help="keep the run directory here")
    args = parser.parse_args()
    run_dir = args.keep or Path(tempfile.mkdtemp(prefix="exo_recording_bench_"))
    domain = args.domain_id if args.domain_id is not None else 150 + os.getpid() % 50
    options = RunOptions(
        scenario=None,
        control_mode=args.control_mode,
        run_dir=run_dir,
        analyze=False,
        domain_id=domain,
    )
    burners: list[subprocess.Popen[bytes]] = []
    cpu: dict[str, float] = {}
    t_start = time.monotonic()
    with Bringup(options) as bringup:
        bringup.start()
        probe = bringup.probe
        assert probe is not None
        wait_until(lambda: probe.last_state is not None, 30.0, "the supervisor", probe.spin)
        probe.set_mode(Mode.HOLD)
        burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(args.load)]
        if args.stall > 0:
            procs = bringup.group.processes
            pid = next(p.popen.pid for p in procs if p.spec.name == "bag_recorder")

            def stall() -> None:
                time.sleep(args.duration / 2)
                os.kill(pid, signal.SIGSTOP)
                time.sleep(args.stall)
                os.kill(pid, signal.SIGCONT)

            threading.Thread(target=stall, daemon=True).start()
        t_end = time.monotonic() + args.duration
        while time.monotonic() < t_end:
            bringup.group.check_alive()
            probe.spin(0.2)
        for proc in bringup.group.processes:
            cpu[proc.spec.name] = _cpu_s(proc.popen.pid)
        for b in burners:
            b.kill()
            b.wait()
    wall = time.monotonic() - t_start
    summary = yaml.safe_load((run_dir / "bag" / SUMMARY_FILE).read_text())
    published = bringup.published
    print(
        f"\n{args.control_mode}, {args.duration:.0f} s held, load {args.load} busy process(es), "
        f"recorder stalled {args.stall:.1f} s; run directory {run_dir}"
    )
    header = f"{'topic':<28} {'published':>10} {'received':>10} {'first #':>8} {'missing':>8} "
    print(header + f"{'lost':>6}")
    for topic, t in sorted(summary["topics"].items()):
        if not t["received"] and topic not in published:
            continue
        seq = t["sequence"]
        print(
            f"{topic:<28} {published.get(topic, '-')!s:>10} {t['received']:>10} "
            f"{seq['first'] if seq['tracked'] else 'n/a'!s:>8} "
            f"{seq['missing'] if seq['tracked'] else 'n/a'!s:>8} "
            f"{t['lost_reported_by_middleware']:>6}"
        )
    intake = summary.get("intake", {})
    print(
        f"recorder hand-off queue: at most {intake.get('max_waiting')} waiting of "
        f"{intake.get('queue_size')}, intake held back {intake.get('intake_held_back')} times"
    )
    print("CPU s per process: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(cpu.items())))
    print(f"wall time {wall:.0f} s")
    if bringup.recording_problems:
        print("verdict: INCOMPLETE (the bringup exits 1)")
        for problem in bringup.recording_problems:
            print(f"  {problem}")
    else:
        print("verdict: complete (received equals published on every loop topic)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
