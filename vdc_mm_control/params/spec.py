"""
The declaration of one parameter and the checks of a value against it (no ROS imports).

A :class:`ParamSpec` is what a spec file (``vdc_mm_control/params/<node>.yaml``, the format of
generate_parameter_library) says about one parameter. :func:`coerce` turns a value read from a
parameter file, the command line or a live change into the declared Python type, and
:func:`check_value` says why a coerced value is invalid. The same two functions run in
:func:`vdc_mm_control.params.resolve` (before a node starts, or in a batch runner without ROS)
and in :class:`vdc_mm_control.ros_common.params.ParameterSet` (declaration and live changes).

Types are the generate_parameter_library names: ``bool``, ``int``, ``double``, ``string`` and
their ``*_array`` forms. A ``double`` accepts an integer (stored as a float); numbers must be
finite. Named validators (``vdc_mm_control::file_exists``, ...) are registered here with
:func:`register_validator`; each takes the value and the spec file's arguments and returns an
error message or None.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from typing import Any, Callable, Dict, Iterable, Optional, Sequence, Tuple, Union

#: generate_parameter_library type names.
TYPES = ('bool', 'int', 'double', 'string', 'bool_array', 'int_array', 'double_array',
         'string_array')
ARRAY_TYPES = frozenset(t for t in TYPES if t.endswith('_array'))
NUMBER_TYPES = frozenset(('int', 'double', 'int_array', 'double_array'))
_RCLPY_NAMES = {'BOOL': 'bool', 'INTEGER': 'int', 'DOUBLE': 'double', 'STRING': 'string',
                'BOOL_ARRAY': 'bool_array', 'INTEGER_ARRAY': 'int_array',
                'DOUBLE_ARRAY': 'double_array', 'STRING_ARRAY': 'string_array'}
_TYPE_WORDS = {'bool': 'a bool', 'int': 'an integer', 'double': 'a number', 'string': 'a string',
               'bool_array': 'a list of bools', 'int_array': 'a list of integers',
               'double_array': 'a list of numbers', 'string_array': 'a list of strings'}

ValidatorFn = Callable[..., Optional[str]]


@dataclass(frozen=True)
class ParamSpec:
    """
    The declaration of one parameter.

    ``type`` is a generate_parameter_library name (``'double_array'``; an rclpy
    ``Parameter.Type`` is accepted too); None infers it from a non-empty ``default``.
    ``default=None`` makes the parameter required. ``min``/``max`` bound numbers and every
    element of number arrays (exclusive when ``min_open``/``max_open``). ``length`` is an exact
    array length: an int, or the name of another array parameter whose length it must equal.
    ``min_length``/``max_length`` bound the length of arrays and strings. ``choices``: the
    allowed values (for an array, of each element). ``validators``: named validators
    ``(name, args)`` of :func:`register_validator`; ``check``: a function returning an error
    message or None.
    """

    name: str
    default: Any
    description: str
    type: Any = None  # noqa: A003 - the natural keyword for callers
    min: Optional[float] = None  # noqa: A003
    max: Optional[float] = None  # noqa: A003
    length: Union[int, str, None] = None
    min_length: Optional[int] = None
    choices: Optional[Sequence[Any]] = None
    read_only: bool = False
    max_length: Optional[int] = None
    unique: bool = False
    min_open: bool = False
    max_open: bool = False
    validators: Tuple[Tuple[str, Tuple[Any, ...]], ...] = ()

    def __post_init__(self) -> None:
        """Normalise ``type`` to its generate_parameter_library name and check the validators."""
        t = self.type
        if t is not None and not isinstance(t, str):
            t = _RCLPY_NAMES.get(getattr(t, 'name', ''), t)
        if t is not None and t not in TYPES:
            raise ValueError(f'ParamSpec {self.name}: unknown type {self.type!r}')
        object.__setattr__(self, 'type', t)
        for vname, _args in self.validators:
            if vname not in _VALIDATORS:
                raise ValueError(f'ParamSpec {self.name}: unknown validator {vname!r} '
                                 f'(known: {", ".join(sorted(_VALIDATORS))})')

    @property
    def ptype(self) -> str:
        """Return the declared type (a generate_parameter_library name)."""
        return self.type if self.type is not None else infer_type(self.name, self.default)

    @property
    def is_array(self) -> bool:
        """Return whether the parameter is an array."""
        return self.ptype in ARRAY_TYPES

    @property
    def is_number(self) -> bool:
        """Return whether the parameter is a number or an array of numbers."""
        return self.ptype in NUMBER_TYPES


def infer_type(name: str, value: Any) -> str:
    """Return the type name of a non-empty example value."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'int'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)):
        if len(value) == 0:
            raise ValueError(f'ParamSpec {name}: give type= for an empty default list')
        if all(isinstance(v, bool) for v in value):
            return 'bool_array'
        if all(isinstance(v, str) for v in value):
            return 'string_array'
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return 'int_array'
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return 'double_array'
    raise ValueError(f'ParamSpec {name}: cannot infer a parameter type from {value!r}')


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def coerce(spec: ParamSpec, value: Any) -> Any:
    """Return ``value`` converted to the spec's Python type, or raise ValueError with a reason."""
    t = spec.ptype
    if value is None:
        raise ValueError('is required but was not set')
    if t == 'bool' and isinstance(value, bool):
        return value
    if t == 'int' and _is_int(value):
        return int(value)
    if t == 'double' and _is_number(value):
        return float(value)
    if t == 'string' and isinstance(value, str):
        return value
    if t in ARRAY_TYPES and (isinstance(value, (list, tuple)) or hasattr(value, 'tolist')):
        items = list(value.tolist() if hasattr(value, 'tolist') else value)
        if t == 'string_array' and all(isinstance(v, str) for v in items):
            return items
        if t == 'bool_array' and all(isinstance(v, bool) for v in items):
            return items
        if t == 'int_array' and all(_is_int(v) for v in items):
            return [int(v) for v in items]
        if t == 'double_array' and all(_is_number(v) for v in items):
            return [float(v) for v in items]
    raise ValueError(f'must be {_TYPE_WORDS[t]}, got {value!r}')


def check_value(spec: ParamSpec, value: Any, lengths: Optional[Dict[str, int]] = None
                ) -> Optional[str]:
    """
    Return why ``value`` (already coerced) is invalid for ``spec``, or None.

    ``lengths`` maps array parameter names to their lengths, for ``length='<other>'``; None
    skips that check (a value checked on its own, before the other parameters are known).
    """
    t = spec.ptype
    numbers: Iterable[float] = ()
    if t in ('double', 'int'):
        numbers = (value,)
    elif t in ('double_array', 'int_array'):
        numbers = value
    for x in numbers:
        if not math.isfinite(x):
            return f'must be finite, got {value!r}'
        if spec.min is not None and (x <= spec.min if spec.min_open else x < spec.min):
            return f"must be {'>' if spec.min_open else '>='} {spec.min}, got {value!r}"
        if spec.max is not None and (x >= spec.max if spec.max_open else x > spec.max):
            return f"must be {'<' if spec.max_open else '<='} {spec.max}, got {value!r}"
    if t in ARRAY_TYPES or t == 'string':
        n = len(value)
        if isinstance(spec.length, int) and n != spec.length:
            return f'must have {spec.length} elements, got {n}'
        if isinstance(spec.length, str) and lengths is not None:
            want = lengths.get(spec.length)
            if want is not None and n != want:
                return (f"must have one element per entry of '{spec.length}' ({want}), "
                        f'got {n}')
        if spec.min_length == 1 and n == 0:
            return 'must not be empty'
        if spec.min_length is not None and n < spec.min_length:
            return f'must have at least {spec.min_length} elements, got {n}'
        if spec.max_length is not None and n > spec.max_length:
            return f'must have at most {spec.max_length} elements, got {n}'
        if spec.unique and t in ARRAY_TYPES and len(set(value)) != n:
            return f'entries must be unique, got {value!r}'
    if spec.choices is not None:
        for item in (value if t in ARRAY_TYPES else [value]):
            if item not in spec.choices:
                return f"must be one of {', '.join(map(repr, spec.choices))}, got {item!r}"
    for vname, args in spec.validators:
        reason = _VALIDATORS[vname](value, *args)
        if reason:
            return reason
    return None


def constraints_text(spec: ParamSpec) -> str:
    """Return the spec's constraints in words (docs tables, rclpy's additional_constraints)."""
    parts = []
    lo = None if spec.min is None else ('> ' if spec.min_open else '>= ') + _num(spec.min)
    hi = None if spec.max is None else ('< ' if spec.max_open else '<= ') + _num(spec.max)
    each = 'each ' if spec.is_array else ''
    if lo and hi and not spec.min_open and not spec.max_open:
        parts.append(f'{each}in [{_num(spec.min)}, {_num(spec.max)}]')
    else:
        parts += [each + s for s in (lo, hi) if s]
    if isinstance(spec.length, int):
        parts.append(f'{spec.length} elements')
    elif isinstance(spec.length, str):
        parts.append(f'one per entry of {spec.length}')
    if spec.min_length == 1:
        parts.append('not empty')
    elif spec.min_length is not None:
        parts.append(f'at least {spec.min_length} elements')
    if spec.max_length is not None:
        parts.append(f'at most {spec.max_length} elements')
    if spec.unique:
        parts.append('unique')
    if spec.choices is not None:
        parts.append(('each one of ' if spec.is_array else 'one of ')
                     + ', '.join(_choice(c) for c in spec.choices))
    for vname, args in spec.validators:
        parts.append(_TEXTS[vname] + (f" ({', '.join(map(str, args))})" if args else ''))
    return '; '.join(parts)


def _num(x: float) -> str:
    return repr(x) if isinstance(x, float) else str(x)


def _choice(c: Any) -> str:
    return c if isinstance(c, str) else _num(c)


# ---------------------------------------------------------------------- named validators
_VALIDATORS: Dict[str, ValidatorFn] = {}
_TEXTS: Dict[str, str] = {}


def register_validator(name: str, text: str) -> Callable[[ValidatorFn], ValidatorFn]:
    """
    Register ``fn(value, *args) -> Optional[str]`` under ``name`` (``'vdc_mm_control::...'``).

    ``text`` states the constraint in the docs' tables (``'an existing file'``).
    """
    def deco(fn: ValidatorFn) -> ValidatorFn:
        _VALIDATORS[name] = fn
        _TEXTS[name] = text
        return fn
    return deco


def validator_names() -> Tuple[str, ...]:
    """Return the names of the registered validators."""
    return tuple(sorted(_VALIDATORS))


@register_validator('vdc_mm_control::file_exists', "an existing file, or '' for the default")
def file_exists(path: str) -> Optional[str]:
    """Return why ``path`` is neither '' nor an existing file, or None."""
    if path and not os.path.isfile(path):
        return f'no such file: {path!r}'
    return None


@register_validator('vdc_mm_control::display_available',
                    'true needs a display ($DISPLAY or $WAYLAND_DISPLAY)')
def display_available(gui: bool) -> Optional[str]:
    """Return why a window cannot open (no display), or None."""
    # pybullet's GUI connect() exits the process when there is no X server: check first.
    if gui and not (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
        return 'needs a display, but $DISPLAY is not set'
    return None


@register_validator('vdc_mm_control::waypoints',
                    'x, y, z triples: at least two points, finite, consecutive ones apart')
def waypoints(value: Sequence[float]) -> Optional[str]:
    """Return why a flat x, y, z list is not a valid set of waypoints, or None."""
    from vdc_mm_control.errors import PlanningError
    from vdc_mm_control.planning.paths import validate_waypoints
    try:
        validate_waypoints(value)
    except PlanningError as exc:
        return str(exc)
    return None
