"""A node's ROS parameters, declared from a config dataclass (:mod:`mp_msgs_py.config`).

One helper for every node: each field becomes a parameter with its default and a
``ParameterDescriptor`` (description with the unit, the range, read-only as the field says);
the node gets the config instance back, and a change of a writable parameter is checked by
the same rule as the dataclass before it is taken.
"""

from typing import Any, Callable, Optional, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node

from mp_msgs_py.config import check_value, ConfigError, Param, params_of

C = TypeVar('C')

_BIG = 1e300  # an open end of a ROS range (the descriptor has no "unbounded")


def descriptor(meta: Param, kind: type) -> ParameterDescriptor:
    """Return the ROS descriptor of a parameter: description, unit, range, choices, read-only."""
    text = meta.description + (f' [{meta.unit}]' if meta.unit else '')
    # ``ros2 param describe`` shows the choices as the constraints (an empty string as '').
    choices = ', '.join("''" if c == '' else str(c) for c in meta.choices)
    if meta.choices:
        text += f' (one of: {choices})'
    d = ParameterDescriptor(description=text, read_only=meta.read_only,
                            additional_constraints=f'one of: {choices}' if choices else '')
    if meta.low is not None or meta.high is not None:
        if kind is float:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(-_BIG if meta.low is None else meta.low),
                to_value=float(_BIG if meta.high is None else meta.high), step=0.0)]
        elif kind is int:
            d.integer_range = [IntegerRange(
                from_value=int(-2**62 if meta.low is None else meta.low),
                to_value=int(2**62 if meta.high is None else meta.high), step=1)]
    return d


def declare_config(node: Node, cls: type[C],
                   on_change: Optional[Callable[[C], None]] = None,
                   check: Optional[Callable[[C], None]] = None) -> C:
    """Declare every parameter of ``cls`` on ``node``; return the config they give.

    Values out of range or of the wrong type are refused by rclpy itself when declared
    (``InvalidParameterValueException``, reported by :func:`mp_msgs_py.nodes.run` in one
    line). A later change of a writable parameter is checked by the dataclass's rule and by
    ``check`` (which refuses by raising ``ConfigError``: a rule across the node's state); the
    new config is handed to ``on_change`` only once the change is made, that is once every
    callback of the node has accepted all of it (an atomic set that another refuses changes
    nothing here either).
    """
    spec = {name: (kind, meta) for name, _, kind, meta in params_of(cls)}
    for name, default, kind, meta in params_of(cls):
        node.declare_parameter(name, default, descriptor(meta, kind))
    values = {name: node.get_parameter(name).value for name in spec}
    try:
        config = cls(**{n: check_value(n, *spec[n], v) for n, v in values.items()})
    except ConfigError as exc:
        # Choices and cross-field rules are not in a ROS descriptor: same one-line error.
        raise ConfigError(exc.name, exc.reason) from None
    current = [config]

    def changed(params: list[Any]) -> Optional[C]:
        mine = {p.name: p.value for p in params if p.name in spec}
        if not mine:
            return None
        checked = {n: check_value(n, *spec[n], v) for n, v in mine.items()}
        return type(current[0])(**{**{n: getattr(current[0], n) for n in spec}, **checked})

    def on_set(params: list[Any]) -> SetParametersResult:
        try:
            new = changed(params)
            if new is not None and check is not None:
                check(new)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_made(params: list[Any]) -> None:
        new = changed(params)  # accepted by on_set: the same values pass again
        if new is not None:
            current[0] = new
            if on_change is not None:
                on_change(new)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(on_made)
    return config
