"""Converters: decoded `TopicTable` columns into the typed series of `series`.

One function per message type of the graph (``*_from_table``) and `BUILDERS`, the role
of `bag_reader.DEFAULT_TOPICS` to its converter (joint states and footplates are built
by `bag_reader.load_exo_bag` itself: they are required, or take a side).

Invariants:

* A series keeps the receive order of its table, and its rows, except the gait phases
  (split by side) and the diagnostics (one sample per status of each message).
* Per-joint arrays are mapped by *name* onto one joint order (canonical joints first):
  a message that lacks a joint, or an array shorter than its name list, gives NaN
  there, never a value of another joint.
* Enumerated fields keep their numeric values; their names come from the constants of
  the type the bag was decoded with (the defaults of this tree when it has none).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Final

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.series import (
    CANONICAL_JOINTS,
    DEFAULT_STATUS_NAMES,
    CableTensionSeries,
    DiagnosticSample,
    DiagnosticSeries,
    FootplateSeries,
    GaitPhaseSeries,
    JointReferenceSeries,
    JointStateSeries,
    SupervisorSeries,
    TorqueCommandSeries,
)
from exo_control.analysis.topic_table import TopicTable
from exo_core.interfaces import Mode


def _joint_columns(
    table: TopicTable, name_path: str, fields: Sequence[str], order: Sequence[str] | None
) -> tuple[tuple[str, ...], list[NDArray[np.float64]]]:
    """Map per-message joint arrays (parallel to ``name``) onto one joint order.

    Args:
        table: Decoded topic.
        name_path: Path of the ``string[] name`` field.
        fields: Numeric array fields parallel to the names.
        order: Joint order to use; by default canonical joints first, then others.

    Returns:
        The joint names and one float array (n, joints) per field, NaN where absent.
    """
    names_col = table.strings[name_path]
    seen: list[str] = []
    for value in names_col.values:
        for name in (value,) if isinstance(value, str) else value:
            if name not in seen:
                seen.append(name)
    if order is None:
        first = [j for j in CANONICAL_JOINTS if j in seen]
        joints = tuple(first + [j for j in seen if j not in CANONICAL_JOINTS])
    else:
        joints = tuple(order)
    n = table.count
    outs = [np.full((n, len(joints)), np.nan, dtype=np.float64) for _ in fields]
    for code, value in enumerate(names_col.values):
        names = (value,) if isinstance(value, str) else value
        rows = np.flatnonzero(names_col.codes == code)
        if rows.size == 0:
            continue
        for col, name in enumerate(names):
            if name not in joints:
                continue
            dst = joints.index(name)
            for out, fname in zip(outs, fields, strict=True):
                src = table.numeric[fname]
                if src.ndim == 2 and col < src.shape[1]:
                    out[rows, dst] = src[rows, col]
    return joints, outs


def joint_states_from_table(table: TopicTable) -> JointStateSeries:
    """Build the joint-state series of a decoded ``sensor_msgs/msg/JointState`` topic."""
    joints, (pos, vel, eff) = _joint_columns(
        table, "name", ("position", "velocity", "effort"), None
    )
    return JointStateSeries(table.stamp_ns(), table.receive_ns, joints, pos, vel, eff)


def joint_reference_from_table(table: TopicTable) -> JointReferenceSeries:
    """Build the reference series of a decoded ``exo_msgs/msg/JointReference`` topic."""
    joints, (pos, vel, acc) = _joint_columns(
        table, "name", ("position", "velocity", "acceleration"), None
    )
    return JointReferenceSeries(table.stamp_ns(), table.receive_ns, joints, pos, vel, acc)


def torque_command_from_table(table: TopicTable) -> TorqueCommandSeries:
    """Build the command series of a decoded ``exo_msgs/msg/JointTorqueCommand`` topic."""
    joints, (eff, pd, grav, sat) = _joint_columns(
        table, "name", ("effort", "effort_pd", "effort_gravity", "saturated"), None
    )
    return TorqueCommandSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        state_stamp_ns=table.stamp_ns("state_stamp"),
        joint_names=joints,
        effort_nm=eff,
        effort_pd_nm=pd,
        effort_gravity_nm=grav,
        saturated=np.nan_to_num(sat, nan=0.0) > 0.5,
        status=table.numeric["status"].astype(np.uint8),
        status_names=table.constant_names("STATUS_") or dict(DEFAULT_STATUS_NAMES),
    )


def supervisor_from_table(table: TopicTable) -> SupervisorSeries:
    """Build the supervisor series of a decoded ``exo_msgs/msg/SupervisorState`` topic."""
    return SupervisorSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        mode=table.numeric["mode"].astype(np.uint8),
        segment_index=table.numeric["segment_index"].astype(np.int64),
        cycle=table.numeric["cycle"].astype(np.int64),
        blending=table.numeric["blending"].astype(np.bool_),
        scenario=table.strings["scenario"].as_str(),
        fault_reason=table.strings["fault_reason"].as_str(),
        mode_names=table.constant_names("MODE_") or {m.value: m.name for m in Mode},
    )


def gait_phase_from_table(table: TopicTable) -> dict[str, GaitPhaseSeries]:
    """Split a decoded ``exo_msgs/msg/GaitPhase`` topic by side."""
    sides = table.strings["side"]
    stamp = table.stamp_ns()
    out: dict[str, GaitPhaseSeries] = {}
    for code, value in enumerate(sides.values):
        side = value if isinstance(value, str) else ",".join(value)
        rows = np.flatnonzero(sides.codes == code)
        if rows.size == 0:
            continue
        out[side.strip().lower() or "unknown"] = GaitPhaseSeries(
            side=side.strip().lower() or "unknown",
            stamp_ns=stamp[rows],
            receive_ns=table.receive_ns[rows],
            phase=table.numeric["phase"][rows].astype(np.uint8),
            event=table.numeric["event"][rows].astype(np.uint8),
            total_force_n=table.floats("total_force")[rows],
        )
    return out


def cable_tensions_from_table(table: TopicTable) -> CableTensionSeries:
    """Build the tension series of a decoded ``exo_msgs/msg/CableTensions`` topic."""
    cables, (tension,) = _joint_columns(table, "cable_name", ("tension",), None)
    joints, (desired, achieved) = _joint_columns(
        table, "joint_name", ("torque_desired", "torque_achieved"), None
    )
    return CableTensionSeries(
        stamp_ns=table.stamp_ns(),
        receive_ns=table.receive_ns,
        cable_names=cables,
        tension_n=tension,
        tension_min_n=table.floats("tension_min"),
        tension_max_n=table.floats("tension_max"),
        joint_names=joints,
        torque_desired_nm=desired,
        torque_achieved_nm=achieved,
        residual_norm_nm=table.floats("residual_norm"),
        feasible=table.numeric["feasible"].astype(np.bool_),
    )


def footplate_from_table(table: TopicTable, side: str) -> FootplateSeries:
    """Build the footplate series of a decoded ``exo_msgs/msg/FootplateReading`` topic."""
    force = table.floats("force")
    return FootplateSeries(side, table.stamp_ns(), table.receive_ns, force.reshape(table.count, -1))


def diagnostics_from_table(table: TopicTable) -> DiagnosticSeries:
    """Flatten a deserialized ``diagnostic_msgs/msg/DiagnosticArray`` topic, KeyValues kept."""
    samples: list[DiagnosticSample] = []
    for msg, receive in zip(table.messages, table.receive_ns.tolist(), strict=True):
        header = getattr(msg, "header", None)
        stamp = getattr(header, "stamp", None)
        stamp_ns = int(getattr(stamp, "sec", 0)) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))
        if stamp_ns == 0:
            stamp_ns = int(receive)
        for status in getattr(msg, "status", ()):
            level = getattr(status, "level", 0)
            level_int = level[0] if isinstance(level, bytes | bytearray) else int(level)
            samples.append(
                DiagnosticSample(
                    stamp_ns=stamp_ns,
                    name=str(getattr(status, "name", "")),
                    level=level_int,
                    message=str(getattr(status, "message", "")),
                    hardware_id=str(getattr(status, "hardware_id", "")),
                    values=tuple(
                        (str(getattr(kv, "key", "")), str(getattr(kv, "value", "")))
                        for kv in getattr(status, "values", ())
                    ),
                )
            )
    return DiagnosticSeries(tuple(samples))


#: Role to the converter of its topic (the roles that need nothing more than the table).
BUILDERS: Final[dict[str, Callable[[TopicTable], object]]] = {
    "joint_reference": joint_reference_from_table,
    "joint_torque_command": torque_command_from_table,
    "supervisor_state": supervisor_from_table,
    "cable_tensions": cable_tensions_from_table,
    "gait_phase": gait_phase_from_table,
    "diagnostics": diagnostics_from_table,
}
