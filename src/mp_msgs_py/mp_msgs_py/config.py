"""A stage's parameters as one dataclass: each once, with its default, unit, range, meaning.

Every stage (sim, tracker, planner, pursuit) and every node's transport settings are a
frozen dataclass whose fields are made with :func:`param`. The same class is what a node
declares as ROS parameters (:mod:`mp_msgs_py.parameters`), what the launcher passes with
``-p name:=value`` and what the in-process runner builds from the same overrides, so a
default exists in exactly one place. ROS-free.
"""

from dataclasses import dataclass, field, fields, MISSING
import difflib
import math
from typing import Any, Iterable, Mapping, Optional, TypeVar

C = TypeVar('C')

SCALARS = (bool, int, float, str)


class ConfigError(ValueError):
    """A parameter value that cannot work; the message names the parameter and why."""

    def __init__(self, name: str, reason: str):
        super().__init__(f'parameter {name}: {reason}')
        self.name = name
        self.reason = reason


@dataclass(frozen=True)
class Param:
    """What a parameter is: its meaning, unit and allowed values."""

    description: str
    unit: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = True
    """Fixed once the node runs (most change the run itself, so they are)."""
    choices: tuple = ()


def param(default: Any, description: str, *, unit: str = '', low: Optional[float] = None,
          high: Optional[float] = None, read_only: bool = True, choices: tuple = ()) -> Any:
    """Return a dataclass field that is a parameter (a scalar default with its metadata)."""
    if not isinstance(default, SCALARS):
        raise TypeError(f'a parameter default must be a scalar, got {default!r}')
    return field(default=default, metadata={'param': Param(description, unit, low, high,
                                                           read_only, tuple(choices))})


def params_of(cls_or_config: Any) -> list[tuple[str, Any, type, Param]]:
    """Return ``(name, default, type, Param)`` of every parameter field, in order."""
    out = []
    for f in fields(cls_or_config):
        meta = f.metadata.get('param')
        if meta is None:
            continue
        assert f.default is not MISSING
        out.append((f.name, f.default, type(f.default), meta))
    return out


def check_value(name: str, kind: type, meta: Param, value: Any) -> Any:
    """Return ``value`` as ``kind`` if it is allowed, else raise :class:`ConfigError`."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if kind is int and isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        value = int(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ConfigError(name, f'must be {kind.__name__}, got {_short(value)}')
    if kind is float and not math.isfinite(value):
        raise ConfigError(name, f'must be finite, got {value}')
    if meta.low is not None and value < meta.low or meta.high is not None and value > meta.high:
        raise ConfigError(name, f'{_short(value)} is out of range [{_fmt(meta.low)}, '
                          f'{_fmt(meta.high)}]{f" {meta.unit}" if meta.unit else ""}')
    if meta.choices and value not in meta.choices:
        raise ConfigError(name, f'must be one of {", ".join(map(str, meta.choices))}, got '
                          f'{_short(value)}')
    return value


def validate(config: Any) -> None:
    """Raise :class:`ConfigError` if a field of ``config`` is not allowed."""
    for name, _, kind, meta in params_of(config):
        value = getattr(config, name)
        checked = check_value(name, kind, meta, value)
        if checked is not value:
            object.__setattr__(config, name, checked)  # 1 -> 1.0: frozen, normalised once


class StageConfig:
    """Base of the config dataclasses: every instance is validated when it is made."""

    def __post_init__(self) -> None:
        validate(self)


def from_parameters(cls: type[C], values: Mapping[str, Any]) -> C:
    """Return ``cls`` with ``values`` (by parameter name) over its defaults.

    Raises:
        ConfigError: for an unknown name (with the nearest known one) or a bad value.

    """
    known = {name: (kind, meta) for name, _, kind, meta in params_of(cls)}
    kwargs = {}
    for name, value in values.items():
        if name not in known:
            raise ConfigError(name, unknown(name, known))
        kwargs[name] = check_value(name, *known[name], value)
    return cls(**kwargs)


def unknown(name: str, known: Iterable[str]) -> str:
    """Return why ``name`` is refused: unknown, with the nearest of ``known`` or all of them."""
    known = list(known)
    near = difflib.get_close_matches(name, known, n=1)
    return 'unknown' + (f" (did you mean '{near[0]}'?)" if near else
                        f'; known: {", ".join(known)}')


def changed(config: Any) -> dict[str, Any]:
    """Return the parameters of ``config`` that differ from their defaults."""
    return {name: getattr(config, name) for name, default, _, _ in params_of(config)
            if getattr(config, name) != default}


def _fmt(x: Optional[float]) -> str:
    return '-inf' if x is None else f'{x:g}'


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + '...'
