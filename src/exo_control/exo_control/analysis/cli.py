"""``analyze``: turn an exoskeleton bag into a report directory (no rclpy needed).

Usage::

    analyze BAG [-o OUTDIR] [--topics TOPIC|ROLE=TOPIC ...] [--no-plots] [--quiet]

Writes ``OUTDIR/metrics.json``, ``OUTDIR/report.md`` and the PNG figures, and prints a
summary. Exit status 0 on success; 1 when the recording is incomplete (one line per
topic and gap on stderr: `exo_control.analysis.completeness`; the report is written
all the same, with the verdict at its top); 2 (with one line on stderr) when the bag is
missing, unreadable or lacks ``/exo/joint_states``, or the arguments are wrong.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from exo_control.analysis.bag_reader import (
    DEFAULT_TOPICS,
    ProgressCallback,
    exo_typestore,
    load_exo_bag,
    resolve_topics,
)
from exo_control.analysis.completeness import Completeness, check_recording
from exo_control.analysis.config import DEFAULT_JOINT_LIMITS_RAD, MetricsConfig
from exo_control.analysis.metrics import BagMetrics, compute_metrics
from exo_control.analysis.report import AnalysisStats, ReportFiles, summary_text, write_report
from exo_control.errors import AnalysisError

#: Bags with fewer messages than this read without a progress bar.
PROGRESS_MIN_MESSAGES = 100_000
EXIT_OK = 0
EXIT_INCOMPLETE = 1
EXIT_USAGE = 2


class ProgressBar:
    """A one-line progress bar on a stream, redrawn at most every 0.1 s.

    On a stream that is not a terminal it prints a line at every quarter instead.
    """

    def __init__(
        self, stream: IO[str], min_total: int = PROGRESS_MIN_MESSAGES, width: int = 30
    ) -> None:
        self.stream = stream
        self.min_total = min_total
        self.width = width
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.start = time.monotonic()
        self.last_draw = 0.0
        self.last_quarter = -1
        self.drawn = False

    def __call__(self, done: int, total: int) -> None:
        """Report `done` of `total` messages read."""
        if total < self.min_total or total <= 0:
            return
        frac = min(done / total, 1.0)
        now = time.monotonic()
        rate = done / max(now - self.start, 1e-9)
        if self.tty:
            if now - self.last_draw < 0.1 and done < total:
                return
            self.last_draw = now
            fill = round(frac * self.width)
            bar = "#" * fill + "." * (self.width - fill)
            self.stream.write(
                f"\rreading [{bar}] {frac * 100:5.1f}% {done}/{total} msgs {rate / 1e3:.0f}k/s"
            )
            self.drawn = True
        else:
            quarter = int(frac * 4)
            if quarter == self.last_quarter:
                return
            self.last_quarter = quarter
            self.stream.write(f"reading {frac * 100:.0f}% ({done}/{total} msgs)\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


@dataclass
class AnalysisRun:
    """Result of `run_analysis`, with the time each stage took.

    Attributes:
        metrics: The sections.
        recording: The verdict on the recording's completeness.
        files: What was written.
        messages: Messages of the topics read.
        seconds: Stage (``read_s``, ``metrics_s``, ``plots_s``, ``report_s``,
            ``total_s``) to its wall time.
    """

    metrics: BagMetrics
    recording: Completeness
    files: ReportFiles
    messages: int
    seconds: dict[str, float] = field(default_factory=dict)


def _parse_limit(text: str) -> tuple[str, tuple[float, float]]:
    """Parse ``JOINT=LO:HI`` (degrees) into a joint name and limits in radians."""
    try:
        joint, _, rng = text.partition("=")
        lo_txt, _, hi_txt = rng.partition(":")
        lo, hi = float(lo_txt), float(hi_txt)
    except ValueError:
        msg = f"bad --limit {text!r}: expected JOINT=LOWER_DEG:UPPER_DEG"
        raise argparse.ArgumentTypeError(msg) from None
    if not joint or not lo < hi:
        msg = f"bad --limit {text!r}: expected JOINT=LOWER_DEG:UPPER_DEG with LOWER < UPPER"
        raise argparse.ArgumentTypeError(msg)
    return joint.strip(), (math.radians(lo), math.radians(hi))


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value > 0 or not math.isfinite(value):
        msg = f"expected a positive number, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``analyze``."""
    roles = ", ".join(f"{s.role} ({s.topic})" for s in DEFAULT_TOPICS)
    parser = argparse.ArgumentParser(
        prog="analyze",
        description="Analyse an exoskeleton bag: tracking, torque, timing, gait, cables, "
        "faults. Writes metrics.json, report.md and PNG figures.",
    )
    parser.add_argument("bag", type=Path, help="rosbag2 directory, .mcap or .db3 file")
    parser.add_argument(
        "-o",
        "--output-dir",
        type=Path,
        default=None,
        metavar="OUTDIR",
        help="report directory (default: <bag>_analysis next to the bag)",
    )
    parser.add_argument(
        "--topics",
        nargs="+",
        default=None,
        metavar="TOPIC",
        help="read only these topics (joint states always), and/or ROLE=/topic to read a "
        f"role from another topic. Roles: {roles}",
    )
    parser.add_argument("--no-plots", action="store_true", help="write no figures")
    parser.add_argument("--quiet", action="store_true", help="print no progress and no summary")
    parser.add_argument(
        "--period-ms", type=_positive, default=1.0, help="nominal control period (default 1)"
    )
    parser.add_argument(
        "--limit",
        action="append",
        type=_parse_limit,
        default=[],
        metavar="JOINT=LO:HI",
        help="joint range of motion in degrees, replaces the default of docs/CONVENTIONS.md "
        "(hip -30:90, knee -120:0, ankle -45:30); repeatable",
    )
    parser.add_argument(
        "--limit-margin-deg",
        type=_positive,
        default=5.0,
        help="distance to a limit that counts as near it (default 5)",
    )
    parser.add_argument(
        "--settle-band",
        type=_positive,
        default=0.02,
        help="settling band as a fraction of the step (default 0.02)",
    )
    parser.add_argument(
        "--msg-dir",
        action="append",
        type=Path,
        default=None,
        metavar="DIR",
        help="directory with the exo_msgs .msg files (default: installed share, then source)",
    )
    return parser


def config_from_args(args: argparse.Namespace) -> MetricsConfig:
    """Build the metrics configuration from parsed arguments."""
    limits = dict(DEFAULT_JOINT_LIMITS_RAD)
    limits.update(dict(args.limit))
    return MetricsConfig(
        period_s=args.period_ms * 1e-3,
        settle_band_fraction=args.settle_band,
        joint_limits_rad=limits,
        limit_margin_rad=math.radians(args.limit_margin_deg),
    )


def default_output_dir(bag: Path) -> Path:
    """``<bag>_analysis`` beside the bag (file suffix dropped)."""
    bag = bag.resolve()
    name = bag.stem if bag.is_file() else bag.name
    return bag.parent / f"{name}_analysis"


def run_analysis(
    bag: Path,
    outdir: Path,
    *,
    cfg: MetricsConfig | None = None,
    topics: Sequence[str] | None = None,
    plots: bool = True,
    msg_dirs: Sequence[Path] | None = None,
    progress: ProgressCallback | None = None,
) -> AnalysisRun:
    """Read a bag, compute the metrics, draw the figures and write the report.

    Args:
        bag: Bag path.
        outdir: Report directory.
        cfg: Metrics configuration.
        topics: ``--topics`` entries.
        plots: Whether to draw figures.
        msg_dirs: Directories with exo_msgs ``.msg`` files.
        progress: Progress callback of the read.

    Returns:
        The metrics, the recording verdict, the files and the stage timings.

    Raises:
        AnalysisError: Missing or unreadable bag, no joint states, bad topics, or the
            report cannot be written.
    """
    cfg = cfg if cfg is not None else MetricsConfig()
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    specs, left_out = resolve_topics(topics)
    store = None
    if msg_dirs:
        store = exo_typestore(msg_dirs)
    data = load_exo_bag(bag, specs, store=store, progress=progress, not_selected=left_out)
    t1 = time.perf_counter()
    seconds["read_s"] = t1 - t0
    metrics = compute_metrics(data, cfg)
    recording = check_recording(data, bag)
    t2 = time.perf_counter()
    seconds["metrics_s"] = t2 - t1
    written = {}
    if plots:
        from exo_control.analysis.plots import write_plots  # matplotlib only when drawing

        try:
            outdir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            msg = f"cannot create {outdir}: {exc.strerror or exc}"
            raise AnalysisError(msg) from None
        written = write_plots(data, outdir, cfg)
    t3 = time.perf_counter()
    seconds["plots_s"] = t3 - t2
    read_messages = sum(data.info.message_counts.get(topic, 0) for topic in data.topics.values())
    stats = AnalysisStats(
        messages_read=read_messages,
        read_s=seconds["read_s"],
        metrics_s=seconds["metrics_s"],
        plots_s=seconds["plots_s"],
    )
    files = write_report(metrics, outdir, written, recording=recording, stats=stats)
    seconds["report_s"] = time.perf_counter() - t3
    seconds["total_s"] = time.perf_counter() - t0
    return AnalysisRun(metrics, recording, files, read_messages, seconds)


def recover_if_needed(bag: Path, *, quiet: bool = False) -> Path:
    """Recover a bag whose recording was killed before analysing it.

    A bag without an MCAP footer or with the recorder's snapshot metadata is rewritten
    into ``<bag>_recovered`` (`exo_control.recording.recover`); others are used as they are.

    Raises:
        AnalysisError: The bag needs recovery and it failed.
    """
    from exo_control.recording.recorder import RecorderError
    from exo_control.recording.recover import needs_recovery, recover_bag

    try:
        if not Path(bag).exists() or not needs_recovery(bag):
            return Path(bag)
        recovered = recover_bag(bag, overwrite=True)
    except RecorderError as exc:
        raise AnalysisError(
            f"cannot read bag {bag}: not closed, and recovery failed: {exc}"
        ) from None
    if not quiet:
        print(f"{bag}: the recording was not closed; analysing the recovered {recovered}")
    return recovered


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``analyze``.

    Args:
        argv: Arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        Exit status: 0 on success, 2 on a usage error or an unusable bag.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    bar = ProgressBar(sys.stderr) if not args.quiet else None
    outdir = args.output_dir if args.output_dir is not None else default_output_dir(args.bag)
    bag = args.bag
    try:
        bag = recover_if_needed(bag, quiet=args.quiet)
        run = run_analysis(
            bag,
            outdir,
            cfg=config_from_args(args),
            topics=args.topics,
            plots=not args.no_plots,
            msg_dirs=args.msg_dir,
            progress=bar,
        )
    except AnalysisError as exc:
        if bar is not None:
            bar.close()
        text = " ".join(str(exc).split())
        sys.stderr.write(f"analyze: error: {text}\n")
        return EXIT_USAGE
    if bar is not None:
        bar.close()
    if not args.quiet:
        sys.stdout.write(summary_text(run.metrics, run.files.report_md, run.recording))
        total = run.seconds["total_s"]
        sys.stdout.write(
            f"  analysed {run.messages} messages in {total:.2f} s "
            f"({run.messages / max(total, 1e-9):,.0f} msg/s)\n"
        )
    problems = run.recording.problems
    for problem in problems:
        sys.stderr.write(f"analyze: recording incomplete: {problem}\n")
    return EXIT_INCOMPLETE if problems else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
