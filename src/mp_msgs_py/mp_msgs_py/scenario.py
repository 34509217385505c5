"""Scenario files: the YAML format, its validation and the plain types it loads into.

Loading checks everything a run depends on and raises :class:`ScenarioError` at the first
problem, naming the file, the line, the field and the reason; :func:`load_scenario` is the
only entry point. The format is documented in the README and by ``scenarios/paper.yaml``.

Every number has documented bounds (:data:`BOUNDS`, the README's table is made from it), so
that a file that loads is a run that ends in bounded time and memory; the file itself is
read only up to :data:`MAX_FILE_BYTES`, and YAML nesting (:data:`MAX_DEPTH`) and size with
aliases expanded (:data:`MAX_NODES`) are checked while it is composed, before any large
structure is built. An error message is one line: control characters escaped, values shown
in brief, at most :data:`MAX_MESSAGE` characters.
"""

from dataclasses import dataclass
import difflib
from importlib import resources
import math
from pathlib import Path
import re
import stat
from typing import Any, Callable, Optional
import unicodedata

from shapely.geometry import Point, Polygon
import yaml

DEFAULT_SCENARIO = 'paper'
"""Name of the scenario shipped as the default: the paper's Section V run."""

_TOL = 1e-9

MAX_FILE_BYTES = 64 * 1024
"""A scenario file larger than this is refused unread (the default is 3.6 kB)."""
MAX_DEPTH = 20
"""Deepest YAML nesting allowed (the default scenario nests 6 deep)."""
MAX_NODES = 20_000
"""Most YAML values a file may hold, every alias counted as the whole of what it repeats."""
MAX_MESSAGE = 300
"""Longest error message, in characters."""
MAX_INT_DIGITS = 30
"""Longest integer literal the YAML reader converts."""
NAME_PATTERN = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,63}')

STRATEGIES = ('catch', 'paper', 'greedy', 'static')
"""How a run uses its pursuers (the planner's ``strategy``): ``paper`` is the paper's method,
``catch`` the project's, ``greedy`` and ``static`` the mission benchmark's baselines."""
DEFAULT_STRATEGY = 'catch'
"""The strategy of a scenario that names none (the planner's parameter overrides it)."""
"""A scenario's or a pursuer's name: it names the run's folder and appears in logs."""


class ScenarioError(ValueError):
    """A scenario file is unreadable or breaks a rule; the message says where and why.

    The message is one line of at most :data:`MAX_MESSAGE` characters: control characters
    (NUL, BEL, line breaks, ...) are escaped, long parts cut.
    """

    def __init__(self, source: str, field: str, reason: str, line: Optional[int] = None):
        source, field, reason = (one_line(str(x), MAX_MESSAGE) for x in (source, field, reason))
        self.source, self.field, self.reason, self.line = source, field, reason, line
        where = f'{source}:{line}' if line else source
        super().__init__(one_line(f'{where}: {field}: {reason}' if field else
                                f'{where}: {reason}', MAX_MESSAGE))


@dataclass(frozen=True)
class Bound:
    """The allowed values of a scenario number: ``[low, high]`` (``(low, ...`` if open)."""

    low: float
    high: float
    unit: str = ''
    low_open: bool = False
    sign: str = ''
    """``'> 0'`` or ``'>= 0'``: said first when broken (the most common mistake)."""
    note: str = ''

    def holds(self, v: float) -> bool:
        """Return whether ``v`` is allowed."""
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high

    def interval(self) -> str:
        """Return the interval as text, ``[0.01, 1000]``."""
        if math.isinf(self.high):
            return f'>= {_num(self.low)}'
        return f'{"(" if self.low_open else "["}{_num(self.low)}, {_num(self.high)}]'

    def problem(self, v: float) -> Optional[str]:
        """Return what is wrong with ``v`` (``must be > 0``), None if it is allowed."""
        if self.sign == '> 0' and not v > 0 or self.sign == '>= 0' and not v >= 0:
            return f'must be {self.sign}'
        if self.holds(v):
            return None
        return f'must be in {self.interval()}{f" {self.unit}" if self.unit else ""}'


_DAY = 86400.0
_SEED_MAX = 2**63 - 1

BOUNDS: dict[str, Bound] = {
    'coordinates': Bound(-1e4, 1e4, 'm', note='every x and y: vertices, poses, entries'),
    'angles': Bound(-100.0, 100.0, 'rad', note='pose theta, scripted heading'),
    'polygon vertices': Bound(3, 1000, note='per polygon (a closing repeat of the first '
                              'point is dropped)'),
    'polygon edges': Bound(1e-3, math.inf, 'm', note='edge length: no repeated vertex'),
    'workspace.obstacles': Bound(0, 200, note='number of obstacles'),
    'pursuers': Bound(1, 100, note='number of pursuers'),
    'pursuers[i].platform_side': Bound(0.01, 100.0, 'm', sign='> 0'),
    'pursuers[i].sensor_radius': Bound(0.01, 1000.0, 'm', sign='> 0'),
    'pursuers[i].v_max': Bound(0.001, 100.0, 'm/s', sign='> 0'),
    'pursuers[i].w_max': Bound(0.01, 100.0, 'rad/s', sign='> 0'),
    'targets.v_max': Bound(0.0, 100.0, 'm/s', low_open=True, sign='> 0',
                           note="and below the slowest pursuer's v_max"),
    'targets.v_min': Bound(0.001, 100.0, 'm/s', note='and at most targets.v_max'),
    'targets.scripted': Bound(0, 1000, note='number of scripted targets'),
    'targets.scripted[i].t_enter': Bound(0.0, _DAY, 's', sign='>= 0'),
    'targets.scripted[i].speed': Bound(0.001, 100.0, 'm/s',
                                       note='and in [targets.v_min, targets.v_max]'),
    'targets.random.rate': Bound(0.0, 10.0, '1/s', low_open=True, sign='> 0',
                                 note='arrivals per second'),
    'targets.random.max_count': Bound(0, 10000),
    'targets.random.seed': Bound(0, _SEED_MAX),
    'targets.random.t_start': Bound(0.0, _DAY, 's', sign='>= 0'),
    'targets.random.t_end': Bound(0.0, _DAY, 's', low_open=True,
                                  note='and > t_start; absent: the end of the run'),
    'sensing.rate': Bound(0.01, 1000.0, 'Hz', sign='> 0',
                          note='its period a whole number of steps'),
    'sensing.noise_sigma': Bound(0.0, 10.0, 'm', sign='>= 0'),
    'sensing.p_detect': Bound(0.0, 1.0, low_open=True),
    'sensing.clutter_rate': Bound(0.0, 10.0, '1/s', sign='>= 0',
                                  note='false alarms per second per sensor'),
    'tracking.k_confirm': Bound(1, 100),
    'coverage.k': Bound(1, 100, note='and at most the number of pursuers'),
    'capture.threshold': Bound(0.001, 100.0, 'm', sign='> 0'),
    'capture.timeframe': Bound(0.0, 3600.0, 's', sign='>= 0'),
    'rewards.w1': Bound(0.0, 1e6, sign='>= 0'),
    'rewards.w2': Bound(0.0, 1e6, sign='>= 0'),
    'rewards.w3': Bound(0.0, 1e6, sign='>= 0'),
    'simulation.duration': Bound(0.0, _DAY, 's', low_open=True, sign='> 0'),
    'simulation.step': Bound(0.001, 1.0, 's', sign='> 0'),
    'simulation.steps': Bound(1, 1_000_000, note="duration / step: the run's length"),
    'simulation.seed': Bound(0, _SEED_MAX),
}
"""The bounds of every number of a scenario file, by field (``[i]``: every entry)."""


def bounds_table() -> str:
    """Return :data:`BOUNDS` (and the file's limits) as the README's markdown table."""
    rows = ['| field | allowed | unit | note |', '| --- | --- | --- | --- |']
    for name, b in BOUNDS.items():
        rows.append(f'| `{name}` | {b.interval()} | {b.unit} | {b.note} |')
    rows.append('| `name`, `pursuers[i].name` | 1 to 64 of `A-Z a-z 0-9 _ . -`, first a '
                "letter or digit | | the run's folder is `output/<name>` |")
    rows.append(f'| the file | at most {MAX_FILE_BYTES // 1024} KiB, nesting {MAX_DEPTH} '
                f'deep, {MAX_NODES} values with aliases expanded, integers of at most '
                f'{MAX_INT_DIGITS} digits, keys plain scalars | | |')
    return '\n'.join(rows)


def _num(x: float) -> str:
    if isinstance(x, int):
        return str(x)
    if math.isinf(x):
        return 'inf'
    if float(x).is_integer() and abs(x) < 1e16:
        return str(int(x))
    return f'{x:g}'


def one_line(text: str, limit: int) -> str:
    """Return ``text`` on one line (control characters escaped), at most ``limit`` long."""
    out = []
    size = 0
    for ch in text:
        if unicodedata.category(ch) in ('Cc', 'Cf', 'Zl', 'Zp', 'Cs', 'Co', 'Cn'):
            ch = ch.encode('unicode_escape', 'backslashreplace').decode('ascii')
        out.append(ch)
        size += len(ch)
        if size > limit:
            break
    text = ''.join(out)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _brief(value: Any, depth: int = 0) -> str:
    """Return a short text of ``value`` (never the whole of a large or deep structure)."""
    if value is None or isinstance(value, (bool, float)):
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() > 64:
            return f'an integer of {int(value.bit_length() * math.log10(2)) + 1} digits'
        return repr(value)
    if isinstance(value, str):
        return repr(value[:40]) + ('...' if len(value) > 40 else '')
    if isinstance(value, (list, tuple)):
        if depth >= 2:
            return '[...]' if value else '[]'
        items = [_brief(v, depth + 1) for v in value[:4]]
        return '[' + ', '.join(items + (['...'] if len(value) > 4 else [])) + ']'
    if isinstance(value, dict):
        if depth >= 2:
            return '{...}' if value else '{}'
        items = [f'{_brief(k, 2)}: {_brief(v, depth + 1)}' for k, v in list(value.items())[:3]]
        return '{' + ', '.join(items + (['...'] if len(value) > 3 else [])) + '}'
    return type(value).__name__


@dataclass(frozen=True)
class PursuerSpec:
    """A pursuer: initial pose, square platform, disc sensor and input bounds."""

    name: str
    x: float
    y: float
    theta: float
    platform_side: float
    sensor_radius: float
    v_max: float
    w_max: float

    @property
    def platform_radius(self) -> float:
        """Radius of the disc circumscribing the (rotating) square platform."""
        return self.platform_side * math.sqrt(0.5)

    @property
    def turn_radius(self) -> float:
        """Minimum turn radius at full speed, ``v_max / w_max``."""
        return self.v_max / self.w_max


@dataclass(frozen=True)
class ScriptedTarget:
    """A target entering S at ``(x, y)`` at time ``t_enter`` with a fixed velocity."""

    t_enter: float
    x: float
    y: float
    heading: float
    speed: float


@dataclass(frozen=True)
class RandomTargets:
    """Targets drawn from the paper's entry model: Poisson arrivals at ``rate``."""

    rate: float
    max_count: int
    seed: int
    t_start: float
    t_end: float


@dataclass(frozen=True)
class TargetModel:
    """Speed bounds of all targets, plus scripted and random arrivals."""

    v_min: float
    v_max: float
    scripted: tuple[ScriptedTarget, ...]
    random: Optional[RandomTargets]


@dataclass(frozen=True)
class Sensing:
    """Disc sensor model: sampling rate, noise, probability of detection, clutter."""

    rate: float
    noise_sigma: float
    p_detect: float
    clutter_rate: float


@dataclass(frozen=True)
class Scenario:
    """A whole run: workspace, robots, targets and every parameter of the paper's method."""

    source: str
    name: str
    boundary: tuple[tuple[float, float], ...]
    obstacles: tuple[tuple[tuple[float, float], ...], ...]
    pursuers: tuple[PursuerSpec, ...]
    targets: TargetModel
    sensing: Sensing
    k_confirm: int
    k_coverage: int
    capture_threshold: float
    capture_timeframe: float
    w1: float
    w2: float
    w3: float
    duration: float
    step: float
    seed: int
    strategy: str = DEFAULT_STRATEGY

    @property
    def workspace(self) -> Polygon:
        """Return S as a shapely polygon."""
        return Polygon(self.boundary)

    def obstacle_polygons(self) -> list[Polygon]:
        """Return the obstacles as shapely polygons."""
        return [Polygon(o) for o in self.obstacles]


class _Map(dict):
    line: int = 0
    key_lines: dict


class _Seq(list):
    line: int = 0
    item_lines: list


class _Loader(yaml.SafeLoader):
    """A safe loader that remembers lines, refuses duplicate keys and limits the tree.

    Nesting deeper than :data:`MAX_DEPTH` and more than :data:`MAX_NODES` values (an alias
    counts as everything it repeats: an alias bomb is refused before anything is built) are
    errors of the composer, that is before any Python object exists.
    """

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if not self.check_event(yaml.AliasEvent):
            self._nodes += 1
            mark = self.peek_event().start_mark
            if self._depth >= MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f'nested deeper than {MAX_DEPTH} levels', mark)
            if self._nodes > MAX_NODES:
                raise yaml.composer.ComposerError(
                    None, None, f'more than {MAX_NODES} values', mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self) -> Any:
        node = super().get_single_node()
        if node is not None:
            _check_expanded_size(node)
        return node


def _check_expanded_size(root: yaml.Node) -> None:
    """Raise ComposerError if ``root`` with its aliases expanded exceeds MAX_NODES values.

    Shared nodes (aliases) are counted once per use, as anything that walks the tree (a
    check, a message) would meet them; a node that contains itself is refused.
    """
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        children = _children(node)
        if finished:
            on_path.discard(id(node))
            size = 1 + sum(sizes[id(c)] for c in children)
            if size > MAX_NODES:
                raise yaml.composer.ComposerError(
                    None, None, f'more than {MAX_NODES} values once its aliases are '
                    'expanded (an alias bomb?)', node.start_mark)
            sizes[id(node)] = size
            continue
        if id(node) in sizes:
            continue
        if id(node) in on_path:
            raise yaml.composer.ComposerError(
                None, None, 'an alias refers to a node that contains it (a recursive '
                'structure)', node.start_mark)
        on_path.add(id(node))
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in sizes)


def _children(node: yaml.Node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _construct_map(loader: _Loader, node: yaml.MappingNode) -> _Map:
    loader.flatten_mapping(node)
    out = _Map()
    out.line, out.key_lines = node.start_mark.line + 1, {}
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(
                None, None, 'a key must be a plain name, not a '
                f'{"list" if isinstance(key_node, yaml.SequenceNode) else "mapping"}',
                key_node.start_mark)
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {_brief(key)}', key_node.start_mark)
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_lines[key] = key_node.start_mark.line + 1
    return out


def _construct_seq(loader: _Loader, node: yaml.SequenceNode) -> _Seq:
    out = _Seq(loader.construct_object(n, deep=True) for n in node.value)
    out.line = node.start_mark.line + 1
    out.item_lines = [n.start_mark.line + 1 for n in node.value]
    return out


def _construct_int(loader: _Loader, node: yaml.ScalarNode) -> int:
    digits = sum(c.isdigit() for c in str(node.value))
    if digits > MAX_INT_DIGITS:
        raise yaml.constructor.ConstructorError(
            None, None, f'an integer of {digits} digits (at most {MAX_INT_DIGITS})',
            node.start_mark)
    return loader.construct_yaml_int(node)


_Loader.add_constructor('tag:yaml.org,2002:map', _construct_map)
_Loader.add_constructor('tag:yaml.org,2002:seq', _construct_seq)
_Loader.add_constructor('tag:yaml.org,2002:int', _construct_int)


class _Reader:
    """Typed access to the loaded tree, each failure a :class:`ScenarioError`."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, reason: str, line: Optional[int] = None) -> None:
        raise ScenarioError(self.source, field, reason, line)

    def mapping(self, value: Any, field: str, line: Optional[int],
                required: tuple[str, ...], optional: tuple[str, ...] = ()) -> _Map:
        if not isinstance(value, dict):
            self.fail(field or '(top level)', f'must be a mapping, got {_kind(value)}', line)
        known = required + optional
        for key in value:
            if not isinstance(key, str) or key not in known:
                close = difflib.get_close_matches(str(key)[:100], known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else (
                    f" (allowed: {', '.join(known)})")
                self.fail(_join(field, key), f'unknown key{hint}', _line_of(value, key))
        for key in required:
            if key not in value:
                self.fail(_join(field, key), 'missing required key', getattr(value, 'line', None))
        return value

    def number(self, m: _Map, key: str, field: str, bound: Optional[Bound] = None,
               check: Optional[Callable[[float], bool]] = None, rule: str = '',
               default: Optional[float] = None) -> float:
        """Return ``m[key]`` as a finite float within ``bound`` and ``check``."""
        path = _join(field, key)
        if key not in m:
            if default is None:
                self.fail(path, 'missing required key', getattr(m, 'line', None))
            return float(default)
        return self.checked(m[key], path, _line_of(m, key), bound, check, rule)

    def checked(self, value: Any, path: str, line: Optional[int], bound: Optional[Bound],
                check: Optional[Callable[[float], bool]] = None, rule: str = '') -> float:
        """Return ``value`` as a finite float within ``bound`` and ``check``."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f'must be a number, got {_kind(value)}', line)
        if isinstance(value, int) and abs(value) > 2**53:
            # Beyond every bound (and float() of it may overflow).
            what = f'must be in {bound.interval()}' if bound else \
                f'must be {rule}' if rule else 'is too large'
            self.fail(path, f'{what}, got {_brief(value)}', line)
        if not math.isfinite(value):
            self.fail(path, f'must be finite, got {value}', line)
        v = float(value)
        problem = bound.problem(v) if bound is not None else None
        if problem:
            self.fail(path, f'{problem}, got {_brief(value)}', line)
        if check is not None and not check(v):
            self.fail(path, f'must be {rule}, got {_brief(value)}', line)
        return v

    def integer(self, m: _Map, key: str, field: str, bound: Bound,
                default: Optional[int] = None, maximum: Optional[int] = None) -> int:
        """Return ``m[key]`` as an int within ``bound`` (and at most ``maximum``)."""
        path = _join(field, key)
        if key not in m:
            if default is None:
                self.fail(path, 'missing required key', getattr(m, 'line', None))
            return default
        value = m[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(path, f'must be an integer, got {_kind(value)}', _line_of(m, key))
        if value < bound.low:
            self.fail(path, f'must be >= {_num(bound.low)}, got {_brief(value)}',
                      _line_of(m, key))
        if value > bound.high:
            self.fail(path, f'must be <= {_num(bound.high)}, got {_brief(value)}',
                      _line_of(m, key))
        return value

    def name(self, m: _Map, key: str, field: str) -> str:
        """Return ``m[key]``, a name (:data:`NAME_PATTERN`)."""
        value = m.get(key)
        if not isinstance(value, str) or not value:
            self.fail(_join(field, key), f'must be a non-empty string, got {_kind(value)}',
                      _line_of(m, key))
        if not NAME_PATTERN.fullmatch(value):
            self.fail(_join(field, key), "must be 1 to 64 letters, digits, '_', '.' or '-', "
                      f'the first a letter or digit, got {_brief(value)}', _line_of(m, key))
        return value

    def sequence(self, m: _Map, key: str, field: str, bound: Optional[Bound] = None) -> _Seq:
        """Return ``m[key]``, a list of a length within ``bound``."""
        value = m[key]
        if not isinstance(value, list):
            self.fail(_join(field, key), f'must be a list, got {_kind(value)}', _line_of(m, key))
        if bound is not None and len(value) < bound.low:
            self.fail(_join(field, key), f'must have at least {_num(bound.low)} entries, got '
                      f'{len(value)}', _line_of(m, key))
        if bound is not None and len(value) > bound.high:
            self.fail(_join(field, key), f'must have at most {_num(bound.high)} entries, got '
                      f'{len(value)}', _line_of(m, key))
        return value

    def coordinates(self, value: Any, field: str, line: Optional[int], names: tuple[str, ...],
                    angle: Optional[int] = None) -> tuple[float, ...]:
        """Return ``value``, a list of len(names) finite numbers, each within its bound.

        Every entry is a coordinate (:data:`BOUNDS` ``coordinates``) but entry ``angle``
        (``angles``).
        """
        form = f'[{", ".join(names)}]'
        if (not isinstance(value, list) or len(value) != len(names) or any(
                isinstance(c, bool) or not isinstance(c, (int, float)) for c in value)):
            self.fail(field, f'must be {form} of {len(names)} finite numbers, got '
                      f'{_brief(value)}', line)
        out = []
        for i, c in enumerate(value):
            bound = BOUNDS['angles' if i == angle else 'coordinates']
            if isinstance(c, int) and abs(c) > 2**53 or not math.isfinite(c) or \
                    bound.problem(float(c)):
                self.fail(field, f'{names[i]} must be finite and in {bound.interval()} '
                          f'{bound.unit}, got {_brief(c)}', line)
            out.append(float(c))
        return tuple(out)

    def point(self, value: Any, field: str, line: Optional[int]) -> tuple[float, float]:
        """Return ``value``, a point [x, y]."""
        x, y = self.coordinates(value, field, line, ('x', 'y'))
        return x, y

    def polygon(self, value: Any, field: str,
                line: Optional[int]) -> tuple[tuple[float, float], ...]:
        """Return a convex polygon, counter-clockwise (a clockwise one is reversed).

        A closed ring (its first point repeated last, within the shortest edge) loses the
        repeat; any other repeated vertex (an edge shorter than :data:`BOUNDS`
        ``polygon edges``) is refused.
        """
        vertices, edges = BOUNDS['polygon vertices'], BOUNDS['polygon edges']
        if not isinstance(value, list) or len(value) < vertices.low:
            self.fail(field, f'must be a list of at least {_num(vertices.low)} points [x, y], '
                      f'got {_kind(value)}', line)
        if len(value) > vertices.high + 1:
            self.fail(field, f'must have at most {_num(vertices.high)} points, got '
                      f'{len(value)}', line)
        pts = [self.point(p, f'{field}[{i}]', _item_line(value, i))
               for i, p in enumerate(value)]
        if math.dist(pts[0], pts[-1]) < edges.low:
            pts.pop()  # a closed ring: the first point repeated last
        n = len(pts)
        if n < vertices.low or n > vertices.high:
            self.fail(field, f'must have {_num(vertices.low)} to {_num(vertices.high)} '
                      f'distinct points, got {n}', line)
        for i in range(n):
            j = (i + 1) % n
            if math.dist(pts[i], pts[j]) < edges.low:
                self.fail(f'{field}[{j}]', f'repeats {field}[{i}] (an edge shorter than '
                          f'{_num(edges.low)} m)', _item_line(value, j))
        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= _TOL:
            self.fail(field, 'is not a simple polygon of positive area', line)
        if poly.convex_hull.area - poly.area > 1e-9 * max(1.0, poly.area):
            self.fail(field, 'is not convex', line)
        # Counter-clockwise order: the cores rely on it.
        return tuple(pts) if poly.exterior.is_ccw else tuple(pts[::-1])


def _kind(value: Any) -> str:
    if value is None:
        return 'nothing (null)'
    return {bool: 'a boolean', int: 'an integer', float: 'a number', str: 'a string'}.get(
        type(value), 'a list' if isinstance(value, list) else
        'a mapping' if isinstance(value, dict) else type(value).__name__) + (
        f' ({_brief(value)})' if isinstance(value, (bool, str)) else '')


def _join(field: str, key: Any) -> str:
    key = key if isinstance(key, str) else _brief(key)
    return f'{field}.{key}' if field else key


def _line_of(m: Any, key: Any) -> Optional[int]:
    return getattr(m, 'key_lines', {}).get(key, getattr(m, 'line', None))


def _item_line(seq: Any, i: int) -> Optional[int]:
    lines = getattr(seq, 'item_lines', None)
    return lines[i] if lines and i < len(lines) else getattr(seq, 'line', None)


_TOP_REQUIRED = ('name', 'workspace', 'pursuers', 'targets', 'sensing', 'tracking', 'coverage',
                 'capture', 'rewards', 'simulation')


def scenario_path(name_or_path: str) -> Path:
    """Return the file of a shipped scenario name (``paper``) or of a path as given."""
    shipped = resources.files('mp_msgs_py') / 'scenarios' / f'{name_or_path}.yaml'
    if '/' not in name_or_path and not name_or_path.endswith(('.yaml', '.yml')):
        return Path(str(shipped))
    return Path(name_or_path)


def shipped_scenarios() -> list[str]:
    """Return the names of the scenarios shipped with this package."""
    folder = resources.files('mp_msgs_py') / 'scenarios'
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith('.yaml'))


def load_scenario(name_or_path: str) -> Scenario:
    """Load and validate a scenario file (or a shipped scenario by name).

    Raises:
        ScenarioError: on the first problem, naming file, line, field and reason.

    """
    path = scenario_path(name_or_path)
    source = str(path)
    try:
        # A pipe, a terminal (/dev/tty, /dev/stdin) or a device may block the read for
        # ever; and every node reads the file again, which only a regular file serves.
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise ScenarioError(source, '', 'is a folder, not a scenario file')
        if not stat.S_ISREG(mode):
            raise ScenarioError(source, '', 'is not a regular file (a pipe, a terminal or a '
                                'device): every node of a run reads the scenario file itself')
        with open(path, 'rb') as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        extra = f' (shipped scenarios: {", ".join(shipped_scenarios())})' if '/' not in \
            name_or_path else ''
        if path != Path(name_or_path) and Path(name_or_path).is_file():
            extra += f'; for the file {name_or_path} in this folder, give ./{name_or_path}'
        raise ScenarioError(source, '', f'no such file{extra}') from None
    except OSError as exc:
        raise ScenarioError(source, '', f'cannot be read: {exc.strerror or exc}') from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(source, '', f'larger than {MAX_FILE_BYTES // 1024} KiB: not a '
                            'scenario file')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = data.count(b'\n', 0, exc.start) + 1
        raise ScenarioError(source, '', f'is not UTF-8 text (byte {exc.start})', line) from None
    return parse_scenario(_load_yaml(text, source), source)


def _load_yaml(text: str, source: str) -> Any:
    """Return the tree of a scenario file's text (limited, see :class:`_Loader`)."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.reader.ReaderError as exc:
        line = text.count('\n', 0, exc.position) + 1
        raise ScenarioError(source, '', f'invalid YAML: unacceptable character '
                            f'#x{exc.character if isinstance(exc.character, int) else 0:04x}',
                            line) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None) or getattr(exc, 'context_mark', None)
        problem = getattr(exc, 'problem', None) or str(exc)
        raise ScenarioError(source, '', f'invalid YAML: {problem}',
                            mark.line + 1 if mark else None) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # Not expected past the loader's limits; still a bad file, never a traceback.
        raise ScenarioError(source, '', f'invalid YAML: {type(exc).__name__}: {exc}') from None


def parse_scenario(tree: Any, source: str = '<scenario>') -> Scenario:
    """Validate an already loaded tree (as from YAML) into a :class:`Scenario`."""
    r = _Reader(source)
    top = r.mapping(tree, '', 1, _TOP_REQUIRED, ('strategy',))
    name = r.name(top, 'name', '')
    strategy = top.get('strategy', DEFAULT_STRATEGY)
    if strategy not in STRATEGIES:
        r.fail('strategy', f'must be one of {", ".join(STRATEGIES)}, got {_brief(strategy)}',
               _line_of(top, 'strategy'))

    ws = r.mapping(top['workspace'], 'workspace', _line_of(top, 'workspace'),
                   ('boundary',), ('obstacles',))
    boundary = r.polygon(ws['boundary'], 'workspace.boundary', _line_of(ws, 'boundary'))
    region = Polygon(boundary)
    obstacles = []
    if 'obstacles' in ws and ws['obstacles'] is not None:
        seq = r.sequence(ws, 'obstacles', 'workspace', BOUNDS['workspace.obstacles'])
        for i, obs in enumerate(seq):
            field = f'workspace.obstacles[{i}]'
            pts = r.polygon(obs, field, _item_line(seq, i))
            poly = Polygon(pts)
            if not region.buffer(_TOL).contains(poly):
                r.fail(field, 'is not inside the workspace boundary', _item_line(seq, i))
            obstacles.append(pts)
    obstacle_polys = [Polygon(o) for o in obstacles]

    pursuers = []
    seq = r.sequence(top, 'pursuers', '', BOUNDS['pursuers'])
    for i, item in enumerate(seq):
        field = f'pursuers[{i}]'
        p = r.mapping(item, field, _item_line(seq, i),
                      ('pose', 'platform_side', 'sensor_radius', 'v_max', 'w_max'), ('name',))
        x, y, theta = r.coordinates(p['pose'], f'{field}.pose', _line_of(p, 'pose'),
                                    ('x', 'y', 'theta'), angle=2)
        spec = PursuerSpec(
            name=r.name(p, 'name', field) if 'name' in p else f'pursuer_{i}',
            x=x, y=y, theta=theta,
            **{key: r.number(p, key, field, BOUNDS[f'pursuers[i].{key}'])
               for key in ('platform_side', 'sensor_radius', 'v_max', 'w_max')})
        body = Point(spec.x, spec.y).buffer(spec.platform_radius, quad_segs=32)
        line = _line_of(p, 'pose')
        if not region.contains(body):
            r.fail(f'{field}.pose', f'platform (radius {spec.platform_radius:.3f} m) is not '
                   'inside the workspace', line)
        for j, obs in enumerate(obstacle_polys):
            if body.intersects(obs):
                r.fail(f'{field}.pose', f'starts in collision with workspace.obstacles[{j}]',
                       line)
        for j, other in enumerate(pursuers):
            gap = math.hypot(spec.x - other.x, spec.y - other.y)
            if gap <= spec.platform_radius + other.platform_radius:
                r.fail(f'{field}.pose', f'starts in collision with pursuers[{j}] '
                       f'(centres {gap:.3f} m apart)', line)
        pursuers.append(spec)
    names_seen = [p.name for p in pursuers]
    if len(set(names_seen)) != len(names_seen):
        r.fail('pursuers', 'pursuer names must be unique', _line_of(top, 'pursuers'))

    targets = _parse_targets(r, top, region, min(p.v_max for p in pursuers))

    s = r.mapping(top['sensing'], 'sensing', _line_of(top, 'sensing'),
                  ('rate', 'noise_sigma', 'p_detect', 'clutter_rate'))
    sensing = Sensing(**{key: r.number(s, key, 'sensing', BOUNDS[f'sensing.{key}'])
                         for key in ('rate', 'noise_sigma', 'p_detect', 'clutter_rate')})

    t = r.mapping(top['tracking'], 'tracking', _line_of(top, 'tracking'), ('k_confirm',))
    k_confirm = r.integer(t, 'k_confirm', 'tracking', BOUNDS['tracking.k_confirm'])
    c = r.mapping(top['coverage'], 'coverage', _line_of(top, 'coverage'), ('k',))
    k_coverage = r.integer(c, 'k', 'coverage', BOUNDS['coverage.k'])
    if k_coverage > len(pursuers):
        r.fail('coverage.k', f'must be <= the number of pursuers ({len(pursuers)}), got '
               f'{k_coverage}', _line_of(c, 'k'))
    cap = r.mapping(top['capture'], 'capture', _line_of(top, 'capture'),
                    ('threshold', 'timeframe'))
    rw = r.mapping(top['rewards'], 'rewards', _line_of(top, 'rewards'), ('w1', 'w2', 'w3'))
    sim = r.mapping(top['simulation'], 'simulation', _line_of(top, 'simulation'),
                    ('duration', 'step', 'seed'))
    step = r.number(sim, 'step', 'simulation', BOUNDS['simulation.step'])
    period = 1.0 / sensing.rate
    ratio = period / step
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        r.fail('simulation.step', f'must divide the sensor period 1/sensing.rate = {period:g} s '
               f'a whole number of times, got {step:g}', _line_of(sim, 'step'))
    capture = {key: r.number(cap, key, 'capture', BOUNDS[f'capture.{key}'])
               for key in ('threshold', 'timeframe')}
    weights = {key: r.number(rw, key, 'rewards', BOUNDS[f'rewards.{key}'])
               for key in ('w1', 'w2', 'w3')}
    duration = r.number(sim, 'duration', 'simulation', BOUNDS['simulation.duration'])
    steps = BOUNDS['simulation.steps']
    if not steps.holds(round(duration / step)):
        r.fail('simulation.duration', f'{duration:g} s is {duration / step:.0f} steps of '
               f'{step:g} s: at most {_num(steps.high)} steps', _line_of(sim, 'duration'))
    return Scenario(
        source=source, name=name, boundary=boundary, obstacles=tuple(obstacles),
        pursuers=tuple(pursuers), targets=targets, sensing=sensing,
        k_confirm=k_confirm, k_coverage=k_coverage,
        capture_threshold=capture['threshold'], capture_timeframe=capture['timeframe'],
        **weights, duration=duration, step=step,
        seed=r.integer(sim, 'seed', 'simulation', BOUNDS['simulation.seed']), strategy=strategy)


def _parse_targets(r: _Reader, top: _Map, region: Polygon, v_pursuer: float) -> TargetModel:
    t = r.mapping(top['targets'], 'targets', _line_of(top, 'targets'),
                  ('v_min', 'v_max'), ('scripted', 'random'))
    v_max = r.number(t, 'v_max', 'targets', BOUNDS['targets.v_max'])
    if v_max >= v_pursuer:
        r.fail('targets.v_max', f'evader max speed {v_max:g} m/s must be below the slowest '
               f"pursuer's v_max ({v_pursuer:g} m/s), or no target can be caught",
               _line_of(t, 'v_max'))
    low = BOUNDS['targets.v_min'].low
    v_min = r.number(t, 'v_min', 'targets', None, lambda v: low <= v <= v_max,
                     f'in [{_num(low)}, targets.v_max = {v_max:g}]')
    scripted = []
    if t.get('scripted') is not None:
        seq = r.sequence(t, 'scripted', 'targets', BOUNDS['targets.scripted'])
        for i, item in enumerate(seq):
            field = f'targets.scripted[{i}]'
            m = r.mapping(item, field, _item_line(seq, i),
                          ('t_enter', 'entry', 'heading', 'speed'))
            x, y = r.point(m['entry'], f'{field}.entry', _line_of(m, 'entry'))
            heading = r.number(m, 'heading', field, BOUNDS['angles'])
            entry = ScriptedTarget(
                t_enter=r.number(m, 't_enter', field, BOUNDS['targets.scripted[i].t_enter']),
                x=x, y=y, heading=heading,
                speed=r.number(m, 'speed', field, None, lambda v: v_min <= v <= v_max,
                               f'in [targets.v_min, targets.v_max] = [{v_min:g}, {v_max:g}]'))
            if region.exterior.distance(Point(x, y)) > 1e-6:
                r.fail(f'{field}.entry', f'({x:g}, {y:g}) is not on the workspace boundary',
                       _line_of(m, 'entry'))
            ahead = Point(x + 1e-3 * math.cos(heading), y + 1e-3 * math.sin(heading))
            if not region.contains(ahead):
                r.fail(f'{field}.heading', f'{heading:g} rad does not point into the workspace',
                       _line_of(m, 'heading'))
            scripted.append(entry)
    rand = None
    if t.get('random') is not None:
        field = 'targets.random'
        m = r.mapping(t['random'], field, _line_of(t, 'random'),
                      ('rate', 'max_count', 'seed'), ('t_start', 't_end'))
        t_start = r.number(m, 't_start', field, BOUNDS['targets.random.t_start'], default=0.0)
        rand = RandomTargets(
            rate=r.number(m, 'rate', field, BOUNDS['targets.random.rate']),
            max_count=r.integer(m, 'max_count', field, BOUNDS['targets.random.max_count']),
            seed=r.integer(m, 'seed', field, BOUNDS['targets.random.seed']),
            t_start=t_start,
            t_end=r.number(m, 't_end', field, BOUNDS['targets.random.t_end'],
                           lambda v: v > t_start, f'> t_start = {t_start:g}')
            if 't_end' in m else math.inf)
    return TargetModel(v_min=v_min, v_max=v_max, scripted=tuple(scripted), random=rand)
