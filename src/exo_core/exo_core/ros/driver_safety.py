"""The safety inputs every joint driver node serves, around its `DriverLoop` (ROS side).

One implementation for the simulated driver and the hardware ones to come, so that the
graph has one fault and reset path:

* `/exo/emergency_stop` (std_srvs/Trigger): latches FaultCode.EMERGENCY_STOP at once; the
  loop applies zero torque from its next control period.
* `/exo/emergency_stop/state` (std_msgs/Bool, True while a button is pressed): latches the
  same fault on True; clear_fault is refused while the last state read is True.
* Single source: every SOURCE_CHECK_PERIOD_S the driver checks that it is the only
  publisher of its states and that one node at most publishes the commands it applies;
  otherwise it latches FaultCode.SECOND_SOURCE naming the publishers (a second driver or
  controller, or a replay on a live graph), and refuses clear_fault while that lasts.

A latched fault is published on /diagnostics at once (`on_fault`), so that the
supervisor goes to FAULT without waiting for the periodic status.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from exo_core import interfaces
from exo_core.driver.loop import DriverLoop
from exo_core.ros import util as ros_util
from exo_core.safety.latch import FaultCode

#: QoS of the e-stop state: reliable, and the last state (only: a late-joining driver
#: must not replay a press that was released) kept for a late joiner.
ESTOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


class DriverSafety:
    """E-stop service and topic, and the single-source check, for one driver node."""

    def __init__(
        self,
        node: Node,
        loop: Callable[[], DriverLoop | None],
        own_topics: Sequence[str],
        input_topics: Sequence[str],
    ) -> None:
        """Serve the e-stop and start the source check.

        Args:
            node: the driver node.
            loop: the driver's loop (None while unconfigured).
            own_topics: topics the driver publishes and must be alone on.
            input_topics: topics the driver applies, which one node at most may publish.
        """
        self._node = node
        self._loop = loop
        self._watch = ros_util.SourceWatch(
            node, {t: True for t in own_topics} | {t: False for t in input_topics}
        )
        self.estop_pressed = False
        self.second_sources: list[str] = []
        node.create_service(Trigger, interfaces.EMERGENCY_STOP, self._on_emergency_stop)
        node.create_subscription(
            Bool, interfaces.EMERGENCY_STOP_STATE, self._on_estop_state, ESTOP_QOS
        )
        node.create_timer(ros_util.SOURCE_CHECK_PERIOD_S, self._check_sources)

    def _trip(self, code: FaultCode, reason: str) -> None:
        loop = self._loop()
        if loop is not None:
            loop.fault(code, reason)

    def _on_emergency_stop(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        loop = self._loop()
        if loop is None:
            res.success, res.message = False, "driver not configured: no torque is applied"
            return res
        self._trip(FaultCode.EMERGENCY_STOP, "emergency stop (service)")
        res.success, res.message = True, "emergency stop latched: zero torque"
        return res

    def _on_estop_state(self, msg: Bool) -> None:
        pressed = bool(msg.data)
        if pressed and not self.estop_pressed:
            self._trip(FaultCode.EMERGENCY_STOP, "emergency stop (button pressed)")
        self.estop_pressed = pressed

    def _check_sources(self) -> None:
        self.second_sources = self._watch.check()
        if self.second_sources:
            self._trip(FaultCode.SECOND_SOURCE, "; ".join(self.second_sources))

    def clear_refusal(self) -> str:
        """Why clear_fault must be refused now ('' if it may go ahead)."""
        if self.estop_pressed:
            return "the emergency stop is still pressed"
        if self.second_sources:
            return "a second source persists: " + "; ".join(self.second_sources)
        return ""
