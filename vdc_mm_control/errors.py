"""
The package's one error hierarchy (no ROS imports).

Every error the package raises on purpose derives from :class:`VdcMmError`, so a caller can catch
the package's refusals in one place and tell them from bugs::

    VdcMmError
    ├── ConfigurationError (ValueError)   a description or a setting cannot be used
    │   ├── ModelError                   the robot description (URDF, joint names, actuators)
    │   └── GainError                    a gain or bound set
    ├── PlanningError (ValueError)        a trajectory cannot be planned
    │   ├── InvalidWaypointsError
    │   ├── UnreachableWaypointError
    │   └── JointLimitError
    ├── MessageError (ValueError)         an incoming message is malformed
    └── StartupError (RuntimeError)       a node cannot start (exit code 2)
        └── ParameterError               a parameter is wrong; names it

``ConfigurationError`` and its subclasses carry ``param``: the name of the node parameter (or
keyword argument) at fault, e.g. ``robot_description_file``, ``wheel_joints``, ``ee_frame``; the
nodes turn them into a :class:`ParameterError` naming that parameter.
"""

from typing import Optional, Sequence


def _rebuild(cls: type, args: tuple, state: dict) -> 'VdcMmError':
    """Return an error of ``cls`` with ``args`` and attributes ``state``, without __init__."""
    err = cls.__new__(cls)
    err.args = args
    err.__dict__.update(state)
    return err


class VdcMmError(Exception):
    """
    Base class of every error the package raises on purpose.

    Picklable whatever a subclass's constructor takes (its message and attributes are kept), so
    that an error raised in a worker process (a process pool, a Dask worker) reaches the caller
    as itself: the default pickling calls ``cls(*args)`` with the formatted message, which a
    constructor such as ``ParameterError(name, reason)`` refuses, and the pool then breaks.
    """

    def __reduce__(self):
        """Rebuild from the message and the attributes (see the class docstring)."""
        return _rebuild, (type(self), self.args, dict(self.__dict__))


class ConfigurationError(VdcMmError, ValueError):
    """A robot description, gain set or setting cannot be used; ``param`` names it."""

    #: The parameter at fault when the subclass does not say otherwise.
    default_param = 'robot_description_file'

    def __init__(self, message: str, param: Optional[str] = None) -> None:
        super().__init__(message)
        self.param = param or self.default_param


class ModelError(ConfigurationError):
    """A robot description cannot be turned into a model; the message names the joint/link."""


class GainError(ConfigurationError):
    """A gain or bound set has a wrong length or an invalid (non-positive, non-finite) value."""

    default_param = 'gains'


class PlanningError(VdcMmError, ValueError):
    """A trajectory cannot be planned; the message says why."""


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


class MessageError(VdcMmError, ValueError):
    """An incoming message is malformed (wrong length, unknown names, non-finite values)."""


class StartupError(VdcMmError, RuntimeError):
    """A node cannot start (hardware missing, bad configuration); the process exits non-zero."""


class ParameterError(StartupError):
    """A parameter has a wrong type, length or value; the message names the parameter."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


def yaml_error_text(exc: Exception) -> str:
    """
    Return a YAML parser error in one line: 'line L, column C: <problem>' (PyYAML's own if bare).

    PyYAML's messages span several lines (context, a copy of the line, a caret); a refusal that
    names the file should fit one.
    """
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None) or str(exc).strip().splitlines()[0]
    if mark is None:
        return problem
    return f'line {mark.line + 1}, column {mark.column + 1}: {problem}'
