"""Is a recording complete? The verdict at the top of every report (no ROS import).

Sources, each used when present:

- the recorder's `recording_summary.yaml` beside the bag: per topic the publishers'
  sequence numbers (first number, jumps), losses the middleware reported, publishers
  whose QoS did not match;
- the bringup's `publisher_counts.yaml`: what each topic's publishers say they sent at
  the end of the run, against what the bag holds;
- the bag itself: in lockstep (a /clock topic) the driver publishes one state every
  period, so a hole in the joint-state stamps is a lost sample.

A late start (the first recorded message is not its publisher's first) fails a run the
bringup managed (it promises the start gate); in a bag recorded by hand it is a note.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from exo_control.analysis.series import ExoBagData
from exo_control.recording.recorder import COMPLETE_KEY, METADATA_FILE, SUMMARY_FILE, count_problems
from exo_core import interfaces

#: The bringup's file of publisher counts (exo_control.bringup.run.PUBLISHER_COUNTS_FILE).
PUBLISHER_COUNTS_FILE = "publisher_counts.yaml"
#: Problems listed by name in report.md (metrics.json has them all).
MAX_LISTED = 20


@dataclass(frozen=True)
class TopicRecord:
    """One topic of the recording.

    Attributes:
        topic: topic name.
        in_bag: messages the bag holds.
        published: what its publishers said they sent (None: not known).
        first_seq: the first recorded publisher sequence number (None: not known).
        missing: messages missing inside the recording by sequence number.
        lost: messages the middleware reported lost.
    """

    topic: str
    in_bag: int
    published: int | None
    first_seq: int | None
    missing: int | None
    lost: int | None


@dataclass(frozen=True)
class Completeness:
    """The verdict.

    Attributes:
        complete: nothing is known to be missing.
        from_first_sample: the recording began with each publisher's first message
            (None: not known).
        closed: the recorder closed the bag (False: killed; recovered or torn).
        problems: one line per topic and kind of loss.
        notes: what was not checked, or is not a loss.
        sources: what the verdict rests on.
        first_state_s: stamp of the first joint state (s since the epoch or sim start).
        last_state_s: stamp of the last joint state.
        topics: per-topic counts.
    """

    complete: bool
    from_first_sample: bool | None
    closed: bool | None
    problems: tuple[str, ...]
    notes: tuple[str, ...]
    sources: tuple[str, ...]
    first_state_s: float | None
    last_state_s: float | None
    topics: tuple[TopicRecord, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain data for metrics.json."""
        return {
            "complete": self.complete,
            "from_first_sample": self.from_first_sample,
            "closed": self.closed,
            "problems": list(self.problems),
            "notes": list(self.notes),
            "sources": list(self.sources),
            "first_state_s": self.first_state_s,
            "last_state_s": self.last_state_s,
            "topics": [asdict(t) for t in self.topics],
        }


def bag_directory(bag: Path) -> Path:
    """The directory that holds the bag's metadata.yaml (a bag file's folder)."""
    bag = Path(bag)
    return bag if bag.is_dir() else bag.parent


def _read_yaml(path: Path) -> dict[str, Any] | None:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _closed(directory: Path) -> bool | None:
    meta = _read_yaml(directory / METADATA_FILE)
    if meta is None:
        return None
    info = meta.get("rosbag2_bagfile_information", {})
    custom = info.get("custom_data") or {}
    if not isinstance(custom, Mapping) or COMPLETE_KEY not in custom:
        return None  # not written by this project's recorder
    return str(custom[COMPLETE_KEY]) == "true"


def lockstep_holes(stamp_ns: np.ndarray[Any, Any]) -> tuple[int, int, int | None]:
    """Holes in a lockstep joint-state stream: (holes, missing periods, first hole's stamp).

    The period is the most common positive step; repeated stamps (a faulted driver
    offers its state again) are no hole.
    """
    stamps = np.unique(stamp_ns)
    if stamps.size < 3:
        return 0, 0, None
    steps = np.diff(stamps)
    values, counts = np.unique(steps, return_counts=True)
    period = int(values[np.argmax(counts)])
    long = steps > period
    if period <= 0 or not np.any(long):
        return 0, 0, None
    missing = int(np.sum(np.round(steps[long] / period).astype(np.int64) - 1))
    first = int(stamps[:-1][long][0])
    return int(np.count_nonzero(long)), missing, first


def check_recording(data: ExoBagData, bag: Path) -> Completeness:
    """Judge the recording of `data`, read from `bag` (its directory or its file)."""
    directory = bag_directory(bag)
    problems: list[str] = []
    notes: list[str] = []
    sources: list[str] = []
    counts = data.info.message_counts
    summary = _read_yaml(directory / SUMMARY_FILE)
    publisher = _read_yaml(directory / PUBLISHER_COUNTS_FILE)
    managed = publisher is not None
    closed = _closed(directory)
    if closed is False:
        problems.append(
            "the recorder did not close the bag (killed): messages after its last flush are missing"
        )
    summary_topics: Mapping[str, Any] = {}
    from_first: bool | None = None
    if summary is not None:
        sources.append(SUMMARY_FILE)
        problems += [str(p) for p in summary.get("problems", [])]
        late = [str(p) for p in summary.get("late_start", [])]
        from_first = not late
        (problems if managed else notes).extend(late)
        topics = summary.get("topics")
        summary_topics = topics if isinstance(topics, Mapping) else {}
    else:
        notes.append(f"no {SUMMARY_FILE}: sequence numbers and middleware losses not checked")
    published: Mapping[str, int] = {}
    if publisher is not None:
        sources.append(PUBLISHER_COUNTS_FILE)
        raw = publisher.get("published") or {}
        published = {str(t): int(n) for t, n in raw.items()} if isinstance(raw, Mapping) else {}
        exact = publisher.get("exact") or []
        problems += count_problems(counts, published, exact=[str(t) for t in exact])
    js = data.joint_states.stamp_ns
    # A lockstep run publishes /clock; the recorder subscribes to it in real time too, so
    # the topic is in every bag (empty in real time, whose stamps follow the wall clock).
    lockstep = counts.get(interfaces.CLOCK, 0) > 0
    if lockstep:
        sources.append("lockstep joint-state stamps")
        holes, missing, first = lockstep_holes(js)
        if holes:
            at = (first - data.t0_ns) * 1e-9 if first is not None else float("nan")
            problems.append(
                f"{data.topics.get('joint_states', '/exo/joint_states')}: {missing} periods "
                f"missing in {holes} hole(s) of the lockstep stamps (first after t={at:.3f} s)"
            )
    records = []
    for topic in sorted(set(counts) | set(published)):
        seq = summary_topics.get(topic, {}).get("sequence", {}) if summary_topics else {}
        tracked = bool(seq.get("tracked")) if seq else False
        records.append(
            TopicRecord(
                topic=topic,
                in_bag=int(counts.get(topic, 0)),
                published=published.get(topic),
                first_seq=seq.get("first") if tracked else None,
                missing=seq.get("missing") if tracked else None,
                lost=summary_topics.get(topic, {}).get("lost_reported_by_middleware")
                if summary_topics
                else None,
            )
        )
    return Completeness(
        complete=not problems,
        from_first_sample=from_first,
        closed=closed,
        problems=tuple(problems),
        notes=tuple(notes),
        sources=tuple(sources),
        first_state_s=float(js.min()) * 1e-9 if js.size else None,
        last_state_s=float(js.max()) * 1e-9 if js.size else None,
        topics=tuple(records),
    )


def render_completeness(rec: Completeness) -> list[str]:
    """The report.md lines of the verdict."""
    verdict = "complete" if rec.complete else "INCOMPLETE"
    known = {True: "yes", False: "no", None: "not known"}
    lines = [
        f"## Recording: {verdict}",
        "",
        f"- from the first sample: {known[rec.from_first_sample]}; closed by the recorder: "
        f"{known[rec.closed]}",
        f"- joint states from {rec.first_state_s} s to {rec.last_state_s} s",
        f"- checked against: {', '.join(rec.sources) or 'nothing (no summary)'}",
    ]
    for p in rec.problems[:MAX_LISTED]:
        lines.append(f"- **missing**: {p}")
    if len(rec.problems) > MAX_LISTED:
        lines.append(f"- ... {len(rec.problems) - MAX_LISTED} more in metrics.json")
    lines += [f"- note: {n}" for n in rec.notes]
    lines += [
        "",
        "| topic | in bag | published | first # | missing | lost |",
        "|---|---|---|---|---|---|",
    ]
    for t in rec.topics:
        cells = [t.topic, t.in_bag, t.published, t.first_seq, t.missing, t.lost]
        lines.append("| " + " | ".join("-" if c is None else str(c) for c in cells) + " |")
    lines.append("")
    return lines
