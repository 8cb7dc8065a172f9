"""Read exoskeleton bags (rosbag2, MCAP or sqlite3) into the typed series of `series`.

No rclpy: exo_msgs types are registered from their ``.msg`` files (`exo_typestore`), or
from the definitions stored in the bag when those files are not found or differ. This
module holds the topics of the graph by role (`DEFAULT_TOPICS`, `resolve_topics`) and
`load_exo_bag`; the work is done by the modules it re-exports from, measured on a
10-minute 1 kHz bag by bench/analysis_throughput.py:

* `bag_topics`: `read_topics`, which picks the fastest way to get a topic's raw CDR
  messages (an MCAP file's chunks through `mcap_chunks`, else a scan of its records,
  else rosbags' message iterator);
* `topic_table`: the messages gathered per topic and decoded in bulk into columns;
* `cdr_layout`: the CDR layout of a flat message type, which lets every message with
  the same sequence lengths and strings decode with one structured numpy view (types
  without one, such as ``/diagnostics``, go through rosbags' ``deserialize_cdr``);
* `converters`: tables into series; `msg_types`: the typestores.

Invariants: `load_exo_bag` always reads the joint states (and fails without them); any
other role that is absent, of another type or undecodable is ``None`` with its reason in
``ExoBagData.absent``, never an error.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final, NamedTuple, cast

from rosbags.typesys.store import Typestore

from exo_control.analysis.bag_topics import BagContents, ProgressCallback, read_topics
from exo_control.analysis.cdr_layout import (
    MAX_TRAILING_BYTES,
    LayoutError,
    Leaf,
    MessageLayout,
    build_layout,
    is_flat,
)
from exo_control.analysis.converters import (
    BUILDERS,
    cable_tensions_from_table,
    diagnostics_from_table,
    footplate_from_table,
    gait_phase_from_table,
    joint_reference_from_table,
    joint_states_from_table,
    supervisor_from_table,
    torque_command_from_table,
)
from exo_control.analysis.msg_types import exo_typestore, find_msg_dirs
from exo_control.analysis.series import (
    CableTensionSeries,
    DiagnosticSeries,
    ExoBagData,
    FootplateSeries,
    GaitPhaseSeries,
    JointReferenceSeries,
    SupervisorSeries,
    TorqueCommandSeries,
)
from exo_control.analysis.topic_table import (
    CHUNK_MESSAGES,
    MAX_LAYOUTS,
    MAX_NEW_LAYOUTS_PER_CHUNK,
    StringColumn,
    TopicTable,
)
from exo_control.errors import AnalysisError
from exo_core import interfaces

__all__ = [
    "CHUNK_MESSAGES",
    "DEFAULT_TOPICS",
    "MAX_LAYOUTS",
    "MAX_NEW_LAYOUTS_PER_CHUNK",
    "MAX_TRAILING_BYTES",
    "BagContents",
    "LayoutError",
    "Leaf",
    "MessageLayout",
    "ProgressCallback",
    "StringColumn",
    "TopicSpec",
    "TopicTable",
    "build_layout",
    "cable_tensions_from_table",
    "diagnostics_from_table",
    "exo_typestore",
    "find_msg_dirs",
    "footplate_from_table",
    "gait_phase_from_table",
    "is_flat",
    "joint_reference_from_table",
    "joint_states_from_table",
    "load_exo_bag",
    "read_topics",
    "resolve_topics",
    "supervisor_from_table",
    "torque_command_from_table",
]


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
        if role in BUILDERS:
            try:
                built[role] = BUILDERS[role](table)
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
