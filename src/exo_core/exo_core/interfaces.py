"""Topics of the exoskeleton graph: name, message type and delivery class (no ROS import).

One table for the recorder (which subscribes to these at start, with types and QoS it
knows, instead of waiting to discover them), the bringup (what it records and checks)
and the analysis. The delivery class says how a topic's samples travel:

- ``LOOP``: the 1 kHz streams (state, reference, command, cable tensions, footplates,
  gait phase) and /clock. Reliable; in lockstep the writers keep every sample until each
  reliable reader has acknowledged it (KEEP_ALL), so a slow recorder slows the
  simulation instead of losing samples; in real time a deep KEEP_LAST history that
  never blocks the loop (docs/RECORDING.md).
- ``STATE``: the supervisor's state. Reliable, TRANSIENT_LOCAL with a deep history, so
  a late joiner sees the recent transitions and none is overwritten by the next.
- ``EVENTS``: /diagnostics: reliable, several publishers, 1 Hz each.
"""

from __future__ import annotations

import enum
from types import MappingProxyType
from typing import Final, NamedTuple


class Delivery(enum.Enum):
    """How a topic's samples travel (see the module docstring)."""

    LOOP = "loop"
    STATE = "state"
    EVENTS = "events"


class TopicInfo(NamedTuple):
    """One topic of the graph."""

    name: str
    msgtype: str
    delivery: Delivery
    single_publisher: bool


JOINT_STATES: Final = "/exo/joint_states"
JOINT_REFERENCE: Final = "/exo/joint_reference"
JOINT_TORQUE_COMMAND: Final = "/exo/joint_torque_command"
SUPERVISOR_STATE: Final = "/exo/supervisor_state"
CABLE_TENSIONS: Final = "/exo/cable_tensions"
FOOTPLATE_LEFT: Final = "/exo/footplate/left"
FOOTPLATE_RIGHT: Final = "/exo/footplate/right"
GAIT_PHASE: Final = "/exo/gait_phase"
DIAGNOSTICS: Final = "/diagnostics"
CLOCK: Final = "/clock"

#: Every topic the graph publishes, in the order the recorder declares them.
GRAPH_TOPICS: Final = MappingProxyType(
    {
        t.name: t
        for t in (
            TopicInfo(JOINT_STATES, "sensor_msgs/msg/JointState", Delivery.LOOP, True),
            TopicInfo(JOINT_REFERENCE, "exo_msgs/msg/JointReference", Delivery.LOOP, True),
            TopicInfo(JOINT_TORQUE_COMMAND, "exo_msgs/msg/JointTorqueCommand", Delivery.LOOP, True),
            TopicInfo(SUPERVISOR_STATE, "exo_msgs/msg/SupervisorState", Delivery.STATE, True),
            TopicInfo(CABLE_TENSIONS, "exo_msgs/msg/CableTensions", Delivery.LOOP, True),
            TopicInfo(FOOTPLATE_LEFT, "exo_msgs/msg/FootplateReading", Delivery.LOOP, True),
            TopicInfo(FOOTPLATE_RIGHT, "exo_msgs/msg/FootplateReading", Delivery.LOOP, True),
            TopicInfo(GAIT_PHASE, "exo_msgs/msg/GaitPhase", Delivery.LOOP, False),
            TopicInfo(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", Delivery.EVENTS, False),
            TopicInfo(CLOCK, "rosgraph_msgs/msg/Clock", Delivery.LOOP, True),
        )
    }
)

#: History a STATE writer keeps for late joiners and slow readers (transitions and the
#: supervisor's periodic state; 1000 covers minutes of it).
STATE_HISTORY_DEPTH: Final = 1000
#: History of a LOOP writer in real time: 5 s at 1 kHz. A reader that stalls longer loses
#: samples, and the recorder counts them (sequence gaps, middleware-reported losses).
REALTIME_LOOP_HISTORY_DEPTH: Final = 5000
#: History of an EVENTS writer (/diagnostics at 1 Hz: 100 s).
EVENTS_HISTORY_DEPTH: Final = 100
