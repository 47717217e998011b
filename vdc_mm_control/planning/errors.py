"""Errors of the trajectory planner (no ROS dependency)."""

from typing import Optional, Sequence


class PlanningError(ValueError):
    """Base class: a trajectory cannot be planned; the message says why."""


class InvalidWaypointsError(PlanningError):
    """The waypoints themselves are malformed (count, NaN/inf, coincident points)."""

    def __init__(self, reason: str, index: Optional[int] = None) -> None:
        self.index = index
        self.reason = reason
        where = '' if index is None else f' (waypoint {index})'
        super().__init__(f'invalid waypoints{where}: {reason}')


class UnreachableWaypointError(PlanningError):
    """
    A waypoint (or the path towards it) cannot be reached by the robot.

    Attributes: ``index`` (0-based waypoint index; for a failure along the path, the waypoint the
    path was heading to), ``reason`` (human-readable), ``point`` (x, y, z in m, or None).
    """

    def __init__(self, index: int, reason: str,
                 point: Optional[Sequence[float]] = None) -> None:
        self.index = int(index)
        self.reason = reason
        self.point = None if point is None else tuple(float(v) for v in point)
        at = '' if self.point is None else ' at (%.4f, %.4f, %.4f) m' % self.point
        super().__init__(f'waypoint {self.index}{at} unreachable: {reason}')


class JointLimitError(PlanningError):
    """The planned motion would exceed a joint position or velocity limit."""

    def __init__(self, joint: str, kind: str, time: float, value: float, limit: float,
                 index: Optional[int] = None) -> None:
        self.joint = joint
        self.kind = kind
        self.time = float(time)
        self.value = float(value)
        self.limit = float(limit)
        self.index = index
        seg = '' if index is None else f' (towards waypoint {index})'
        super().__init__(
            f'joint {joint!r} {kind} {value:.4g} beyond its limit {limit:.4g} at t={time:.3f} s'
            f'{seg}; lengthen duration or move the waypoints')
