"""
Typed, validated ROS parameters: one declaration, the same checks at start-up and on live changes.

Usage in a node::

    SPECS = (
        ParamSpec('rate', 100.0, 'bus loop rate [Hz]', min=1.0, max=2000.0),
        ParamSpec('joints', ['a', 'b'], 'joints this driver owns', read_only=True, min_length=1),
        ParamSpec('mode', 'vdc', 'controller type', choices=('vdc', 'pd')),
        ParamSpec('gains', [1.0, 2.0], 'one gain per joint', length='joints', min=0.0),
    )
    self.params = ParameterSet(self, SPECS, on_change=self._apply)
    rate = self.params['rate']

Numbers are declared with dynamic typing so that ``500`` in a YAML file is accepted for a float
parameter (and stored as 500.0); any other wrong type, a wrong length, a value out of range, a
non-finite number or a string outside ``choices`` raises :class:`ParameterError` at start-up
(the process exits non-zero with the parameter's name) and is refused, with the reason, on a
live change.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vdc_mm_control.ros_common.errors import ParameterError

_T = Parameter.Type
_FLOAT_MAX = 1.0e300

CheckFn = Callable[[Any], Optional[str]]
CrossCheckFn = Callable[[Dict[str, Any]], Optional[Tuple[str, str]]]


@dataclass(frozen=True)
class ParamSpec:
    """
    The declaration of one parameter.

    ``default=None`` makes the parameter required (it must come from YAML or the command line);
    then ``type`` must be given. ``length`` is an exact array length: an int, or the name of
    another (array) parameter whose length it must equal. ``min``/``max`` apply to numbers and to
    every element of number arrays. ``check`` returns an error message or None.
    """

    name: str
    default: Any
    description: str
    type: Optional[_T] = None  # noqa: A003 - the natural keyword for callers
    min: Optional[float] = None  # noqa: A003
    max: Optional[float] = None  # noqa: A003
    length: Union[int, str, None] = None
    min_length: Optional[int] = None
    choices: Optional[Sequence[str]] = None
    read_only: bool = False
    check: Optional[CheckFn] = None

    @property
    def ptype(self) -> _T:
        """Return the declared parameter type."""
        if self.type is not None:
            return self.type
        return _infer_type(self.name, self.default)


def _infer_type(name: str, value: Any) -> _T:
    if isinstance(value, bool):
        return _T.BOOL
    if isinstance(value, int):
        return _T.INTEGER
    if isinstance(value, float):
        return _T.DOUBLE
    if isinstance(value, str):
        return _T.STRING
    if isinstance(value, (list, tuple)):
        if len(value) == 0:
            raise ValueError(f'ParamSpec {name}: give type= for an empty default list')
        if all(isinstance(v, bool) for v in value):
            return _T.BOOL_ARRAY
        if all(isinstance(v, str) for v in value):
            return _T.STRING_ARRAY
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return _T.INTEGER_ARRAY
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return _T.DOUBLE_ARRAY
    raise ValueError(f'ParamSpec {name}: cannot infer a parameter type from {value!r}')


_NUMERIC = (_T.DOUBLE, _T.INTEGER, _T.DOUBLE_ARRAY, _T.INTEGER_ARRAY)
_ARRAYS = (_T.DOUBLE_ARRAY, _T.INTEGER_ARRAY, _T.STRING_ARRAY, _T.BOOL_ARRAY)
_TYPE_NAMES = {
    _T.BOOL: 'a bool', _T.INTEGER: 'an integer', _T.DOUBLE: 'a number',
    _T.STRING: 'a string', _T.BOOL_ARRAY: 'a list of bools',
    _T.INTEGER_ARRAY: 'a list of integers', _T.DOUBLE_ARRAY: 'a list of numbers',
    _T.STRING_ARRAY: 'a list of strings',
}


def coerce(spec: ParamSpec, value: Any) -> Any:
    """Return ``value`` converted to the spec's Python type, or raise ValueError with a reason."""
    t = spec.ptype
    expected = _TYPE_NAMES.get(t, str(t))
    if value is None:
        raise ValueError('is required but was not set')
    if t == _T.BOOL:
        if isinstance(value, bool):
            return value
    elif t == _T.INTEGER:
        if isinstance(value, int) and not isinstance(value, bool):
            return int(value)
    elif t == _T.DOUBLE:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif t == _T.STRING:
        if isinstance(value, str):
            return value
    elif t in _ARRAYS:
        if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
            items = list(value.tolist() if hasattr(value, 'tolist') else value)
            if t == _T.STRING_ARRAY and all(isinstance(v, str) for v in items):
                return items
            if t == _T.BOOL_ARRAY and all(isinstance(v, bool) for v in items):
                return items
            if t == _T.INTEGER_ARRAY and all(
                    isinstance(v, int) and not isinstance(v, bool) for v in items):
                return [int(v) for v in items]
            if t == _T.DOUBLE_ARRAY and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
                return [float(v) for v in items]
    raise ValueError(f'must be {expected}, got {value!r}')


def check_value(spec: ParamSpec, value: Any, lengths: Dict[str, int]) -> Optional[str]:
    """Return why ``value`` (already coerced) is invalid for ``spec``, or None."""
    t = spec.ptype
    numbers: Iterable[float] = ()
    if t in (_T.DOUBLE, _T.INTEGER):
        numbers = (value,)
    elif t in (_T.DOUBLE_ARRAY, _T.INTEGER_ARRAY):
        numbers = value
    for x in numbers:
        if not math.isfinite(x):
            return f'must be finite, got {value!r}'
        if spec.min is not None and x < spec.min:
            return f'must be >= {spec.min}, got {value!r}'
        if spec.max is not None and x > spec.max:
            return f'must be <= {spec.max}, got {value!r}'
    if t in _ARRAYS:
        if isinstance(spec.length, int) and len(value) != spec.length:
            return f'must have {spec.length} elements, got {len(value)}'
        if isinstance(spec.length, str):
            want = lengths.get(spec.length)
            if want is not None and len(value) != want:
                return (f"must have one element per entry of '{spec.length}' ({want}), "
                        f'got {len(value)}')
        if spec.min_length is not None and len(value) < spec.min_length:
            return f'must have at least {spec.min_length} elements, got {len(value)}'
    if spec.choices is not None:
        items = value if t == _T.STRING_ARRAY else [value]
        for item in items:
            if item not in spec.choices:
                return f"must be one of {', '.join(map(repr, spec.choices))}, got {item!r}"
    if spec.check is not None:
        return spec.check(value)
    return None


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    t = spec.ptype
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    d.type = t.value
    constraints: List[str] = []
    if t in _NUMERIC:
        # Numbers accept an int where a float is declared: dynamic typing, checked here.
        d.dynamic_typing = True
        d.type = ParameterType.PARAMETER_NOT_SET
        lo = -_FLOAT_MAX if spec.min is None else spec.min
        hi = _FLOAT_MAX if spec.max is None else spec.max
        if t == _T.DOUBLE:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi))]
        elif t == _T.INTEGER and spec.min is not None and spec.max is not None:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        if spec.min is not None or spec.max is not None:
            constraints.append(f'range [{spec.min}, {spec.max}]')
    if spec.length is not None:
        constraints.append(f'length {spec.length}')
    if spec.min_length is not None:
        constraints.append(f'at least {spec.min_length} elements')
    if spec.choices is not None:
        constraints.append('one of ' + ', '.join(spec.choices))
    d.additional_constraints = '; '.join(constraints)
    return d


class ParameterSet:
    """
    Declares, validates and tracks a node's parameters.

    ``values`` always holds the current, validated values (numbers coerced). ``cross_check``
    receives the full candidate dict and returns ``(parameter_name, reason)`` for combinations
    that are invalid (e.g. a gain list whose length does not match the joints), else None.
    ``on_change`` is called with the names that changed after a live change was accepted.
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec],
                 cross_check: Optional[CrossCheckFn] = None,
                 on_change: Optional[Callable[[List[str]], None]] = None) -> None:
        self._node = node
        self._specs: Dict[str, ParamSpec] = {s.name: s for s in specs}
        self._cross_check = cross_check
        self._on_change = on_change
        self.values: Dict[str, Any] = {}
        for spec in specs:
            self.values[spec.name] = self._declare(spec)
        self._validate_all(self.values, raise_error=True)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def __getitem__(self, name: str) -> Any:
        """Return the current value of a parameter."""
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        """Return whether the set declares ``name``."""
        return name in self._specs

    def _declare(self, spec: ParamSpec) -> Any:
        desc = _descriptor(spec)
        try:
            empty = isinstance(spec.default, (list, tuple)) and len(spec.default) == 0
            if desc.dynamic_typing:  # numbers: None (required) or [] are fine as defaults
                value = self._node.declare_parameter(
                    spec.name, [] if empty else spec.default, desc).value
            elif spec.default is None or empty:
                # required, or an empty list (rclpy would infer BYTE_ARRAY from [])
                value = self._node.declare_parameter(spec.name, spec.ptype, desc).value
                if value is None and empty:
                    value = []
            else:
                default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
                value = self._node.declare_parameter(spec.name, default, desc).value
        except ParameterException as exc:  # wrong type or range given as an override
            raise ParameterError(spec.name, str(exc)) from exc
        except Exception as exc:  # noqa: B902 - rclpy raises several types here
            raise ParameterError(spec.name, str(exc)) from exc
        if value is None and spec.ptype in _ARRAYS and spec.default is not None:
            value = []  # a YAML `[]` override arrives as NOT_SET: it means an empty list
        try:
            return coerce(spec, value)
        except ValueError as exc:
            raise ParameterError(spec.name, str(exc)) from exc

    def _lengths(self, values: Dict[str, Any]) -> Dict[str, int]:
        return {k: len(v) for k, v in values.items() if isinstance(v, list)}

    def _validate_all(self, values: Dict[str, Any], raise_error: bool) -> Optional[str]:
        lengths = self._lengths(values)
        for name, spec in self._specs.items():
            reason = check_value(spec, values[name], lengths)
            if reason is not None:
                if raise_error:
                    raise ParameterError(name, reason)
                return f"parameter '{name}': {reason}"
        if self._cross_check is not None:
            problem = self._cross_check(values)
            if problem is not None:
                name, reason = problem
                if raise_error:
                    raise ParameterError(name, reason)
                return f"parameter '{name}': {reason}"
        return None

    def _on_set(self, params: List[Parameter]) -> SetParametersResult:
        candidate = dict(self.values)
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            try:
                candidate[p.name] = coerce(spec, p.value)
            except ValueError as exc:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}': {exc}")
        reason = self._validate_all(candidate, raise_error=False)
        if reason is not None:
            self._node.get_logger().warn(f'refused parameter change: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params: List[Parameter]) -> None:
        changed = []
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            self.values[p.name] = coerce(spec, p.value)
            changed.append(p.name)
        if changed and self._on_change is not None:
            self._on_change(changed)
