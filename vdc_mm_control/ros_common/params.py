"""
Typed, validated ROS parameters: one declaration, the same checks at start-up and on live changes.

The declarations come from the node's spec file (:mod:`vdc_mm_control.params`, no ROS), the
checks (:func:`~vdc_mm_control.params.coerce`, :func:`~vdc_mm_control.params.check_value`) too;
this module declares them with rclpy and validates live changes. Usage in a node::

    SPECS = specs('wheel_base_driver')          # vdc_mm_control/params/wheel_base_driver.yaml
    self.params = ParameterSet(self, SPECS, cross_check=_cross_check, on_change=self._apply)
    rate = self.params['command_rate']

Numbers are declared with dynamic typing so that ``500`` in a YAML file is accepted for a float
parameter (and stored as 500.0); any other wrong type, a wrong length, a value out of range, a
non-finite number or a value outside the allowed ones raises :class:`ParameterError` at start-up
(the process exits with code 2 naming the parameter) and is refused, with the reason, on a live
change.

In a process started by :func:`vdc_mm_control.ros_common.node_main.run_node`, the values come
from :func:`vdc_mm_control.params.resolve_specs` over the process's ``--params-file``/``-p``
arguments (registered with :func:`use_startup_sources`) and are declared with
``ignore_override=True``: the node sees exactly what the package's resolver computed, never
rcl's merge of the same files (which silently keeps an earlier value of another type).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vdc_mm_control.errors import ParameterError
from vdc_mm_control.params import (check_value, coerce, constraints_text,  # noqa: F401
                                   ParamSpec, resolve_specs)
from vdc_mm_control.params.rcl_yaml import Section

_T = Parameter.Type
_FLOAT_MAX = 1.0e300
#: rclpy's type of each spec type.
RCLPY_TYPES = {'bool': _T.BOOL, 'int': _T.INTEGER, 'double': _T.DOUBLE, 'string': _T.STRING,
               'bool_array': _T.BOOL_ARRAY, 'int_array': _T.INTEGER_ARRAY,
               'double_array': _T.DOUBLE_ARRAY, 'string_array': _T.STRING_ARRAY}

CrossCheckFn = Callable[[Dict[str, Any]], Optional[Tuple[str, str]]]
_UNSET = object()
_STARTUP: Optional[List[List[Section]]] = None


def use_startup_sources(loaded: Optional[List[List[Section]]]) -> None:
    """
    Register the process's parameter sources (read files and ``-p`` rules; None: forget them).

    Called by ``run_node`` before the node is created; every later :class:`ParameterSet`
    declares its parameters with the values resolved from them.
    """
    global _STARTUP
    _STARTUP = loaded


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    t = spec.ptype
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                            additional_constraints=constraints_text(spec))
    d.type = RCLPY_TYPES[t].value
    if spec.is_number:
        # Numbers accept an int where a float is declared: dynamic typing, checked here.
        d.dynamic_typing = True
        d.type = ParameterType.PARAMETER_NOT_SET
        lo = -_FLOAT_MAX if spec.min is None else spec.min
        hi = _FLOAT_MAX if spec.max is None else spec.max
        if t == 'double':
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi))]
        elif t == 'int' and spec.min is not None and spec.max is not None:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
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
        resolved: Dict[str, Any] = {}
        if _STARTUP is not None:   # started by run_node: the resolver decides, not rcl's merge
            resolved = resolve_specs(specs, node.get_fully_qualified_name(), _STARTUP,
                                     strict=False).values
        for spec in specs:
            self.values[spec.name] = self._declare(spec, resolved.get(spec.name, _UNSET))
        self._validate_all(self.values, raise_error=True)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def __getitem__(self, name: str) -> Any:
        """Return the current value of a parameter."""
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        """Return whether the set declares ``name``."""
        return name in self._specs

    def _declare(self, spec: ParamSpec, resolved: Any = _UNSET) -> Any:
        """Declare one parameter: with ``resolved`` (overrides ignored), else as rclpy merges."""
        desc = _descriptor(spec)
        fixed = resolved is not _UNSET
        initial = resolved if fixed else spec.default
        if isinstance(initial, tuple):
            initial = list(initial)
        empty = isinstance(initial, list) and len(initial) == 0
        if empty and not desc.dynamic_typing:
            # An empty string array declared by type alone stays "not initialized": rclpy then
            # refuses every get_parameters call naming it (ros2 param get/dump fail for the
            # whole node). Declared dynamically with the value [], checked here on every set.
            desc.dynamic_typing = True
            desc.type = ParameterType.PARAMETER_NOT_SET
        try:
            if initial is None and not desc.dynamic_typing:
                # required: declared by its type (an empty list is dynamic, see above)
                value = self._node.declare_parameter(spec.name, RCLPY_TYPES[spec.ptype], desc,
                                                     ignore_override=fixed).value
            else:  # numbers with dynamic typing: None (required) or [] are fine as values
                value = self._node.declare_parameter(spec.name, initial, desc,
                                                     ignore_override=fixed).value
        except ParameterException as exc:  # wrong type or range given as an override
            raise ParameterError(spec.name, str(exc)) from exc
        except Exception as exc:  # noqa: B902 - rclpy raises several types here
            raise ParameterError(spec.name, str(exc)) from exc
        if value is None and spec.is_array and (fixed or spec.default is not None):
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
