"""``/diagnostics`` publishing (a small diagnostic_updater) and logs of rejected input."""

from __future__ import annotations

import time
from typing import Callable, Dict, List, Mapping, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from vdc_mm_control.ros_common import qos

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

#: What a task callback returns: level (OK/WARN/ERROR/STALE), message, key-value details.
TaskResult = Tuple[bytes, str, Mapping[str, object]]


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


class Diagnostics:
    """
    Publishes one DiagnosticStatus per task on ``/diagnostics`` every ``period`` seconds.

    Status names follow diagnostic_updater: ``"<node name>: <task>"``. The timer runs on the
    steady clock, so diagnostics keep coming while simulated time is paused.
    """

    def __init__(self, node: Node, hardware_id: str, period: float = 1.0,
                 topic: str = '/diagnostics') -> None:
        self._node = node
        self._hardware_id = hardware_id
        self._tasks: List[Tuple[str, Callable[[], TaskResult]]] = []
        self._pub = node.create_publisher(DiagnosticArray, topic, qos.DIAGNOSTICS)
        self._timer = node.create_timer(period, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add_task(self, name: str, fn: Callable[[], TaskResult]) -> None:
        """Register a task; ``fn`` is called at every publication."""
        self._tasks.append((name, fn))

    def status(self) -> List[DiagnosticStatus]:
        """Evaluate every task now and return the statuses."""
        out = []
        for name, fn in self._tasks:
            try:
                level, message, values = fn()
            except Exception as exc:  # noqa: B902 - a broken task must not kill the node
                level, message, values = ERROR, f'diagnostic task failed: {exc!r}', {}
            st = DiagnosticStatus()
            st.level = level
            st.name = f'{self._node.get_name()}: {name}'
            st.message = message or ('OK' if level == OK else 'see values')
            st.hardware_id = self._hardware_id
            st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
            out.append(st)
        return out

    def publish(self) -> None:
        """Publish all task statuses now."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = self.status()
        self._pub.publish(msg)


class RejectLog:
    """Counts rejected messages of one input, warns at most once per ``throttle`` seconds."""

    def __init__(self, node: Node, what: str, throttle: float = 1.0) -> None:
        self._node = node
        self.what = what
        self._throttle = throttle
        self._last_log = -1.0e9
        self._suppressed = 0
        self.count = 0
        self.last_reason: Optional[str] = None

    def reject(self, reason: str) -> None:
        """Record a rejected message and warn (throttled)."""
        self.count += 1
        self.last_reason = reason
        now = time.monotonic()
        if now - self._last_log >= self._throttle:
            extra = f' ({self._suppressed} more since last warning)' if self._suppressed else ''
            self._node.get_logger().warn(f'{self.what}: rejected message: {reason}{extra}')
            self._last_log = now
            self._suppressed = 0
        else:
            self._suppressed += 1

    def values(self) -> Dict[str, object]:
        """Key-values for a diagnostics task."""
        return {f'{self.what} rejected': self.count,
                f'{self.what} last rejection': self.last_reason or '-'}

    def level(self) -> bytes:
        """WARN once anything was rejected, else OK."""
        return WARN if self.count else OK
