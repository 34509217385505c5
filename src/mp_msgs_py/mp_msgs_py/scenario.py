"""Scenario files: the YAML format, its validation and the plain types it loads into.

Loading checks everything a run depends on and raises :class:`ScenarioError` at the first
problem, naming the file, the line, the field and the reason; :func:`load_scenario` is the
only entry point. The format is documented in the README and by ``scenarios/paper.yaml``.
"""

from dataclasses import dataclass
import difflib
from importlib import resources
import math
from pathlib import Path
from typing import Any, Callable, Optional

from shapely.geometry import Point, Polygon
import yaml

DEFAULT_SCENARIO = 'paper'
"""Name of the scenario shipped as the default: the paper's Section V run."""

_TOL = 1e-9


class ScenarioError(ValueError):
    """A scenario file is unreadable or breaks a rule; the message says where and why."""

    def __init__(self, source: str, field: str, reason: str, line: Optional[int] = None):
        self.source, self.field, self.reason, self.line = source, field, reason, line
        where = f'{source}:{line}' if line else source
        super().__init__(f'{where}: {field}: {reason}' if field else f'{where}: {reason}')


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
    """A safe loader that remembers lines and refuses duplicate keys."""


def _construct_map(loader: _Loader, node: yaml.MappingNode) -> _Map:
    loader.flatten_mapping(node)
    out = _Map()
    out.line, out.key_lines = node.start_mark.line + 1, {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {key!r}', key_node.start_mark)
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_lines[key] = key_node.start_mark.line + 1
    return out


def _construct_seq(loader: _Loader, node: yaml.SequenceNode) -> _Seq:
    out = _Seq(loader.construct_object(n, deep=True) for n in node.value)
    out.line = node.start_mark.line + 1
    out.item_lines = [n.start_mark.line + 1 for n in node.value]
    return out


_Loader.add_constructor('tag:yaml.org,2002:map', _construct_map)
_Loader.add_constructor('tag:yaml.org,2002:seq', _construct_seq)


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
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else (
                    f" (allowed: {', '.join(known)})")
                self.fail(_join(field, key), f'unknown key{hint}', _line_of(value, key))
        for key in required:
            if key not in value:
                self.fail(_join(field, key), 'missing required key', getattr(value, 'line', None))
        return value

    def number(self, m: _Map, key: str, field: str,
               check: Optional[Callable[[float], bool]] = None, rule: str = '',
               default: Optional[float] = None) -> float:
        path = _join(field, key)
        if key not in m:
            if default is None:
                self.fail(path, 'missing required key', getattr(m, 'line', None))
            return float(default)
        value = m[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f'must be a number, got {_kind(value)}', _line_of(m, key))
        if not math.isfinite(value):
            self.fail(path, f'must be finite, got {value}', _line_of(m, key))
        if check is not None and not check(float(value)):
            self.fail(path, f'must be {rule}, got {value}', _line_of(m, key))
        return float(value)

    def integer(self, m: _Map, key: str, field: str, minimum: int,
                default: Optional[int] = None) -> int:
        path = _join(field, key)
        if key not in m:
            if default is None:
                self.fail(path, 'missing required key', getattr(m, 'line', None))
            return default
        value = m[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(path, f'must be an integer, got {_kind(value)}', _line_of(m, key))
        if value < minimum:
            self.fail(path, f'must be >= {minimum}, got {value}', _line_of(m, key))
        return value

    def string(self, m: _Map, key: str, field: str) -> str:
        value = m.get(key)
        if not isinstance(value, str) or not value:
            self.fail(_join(field, key), f'must be a non-empty string, got {_kind(value)}',
                      _line_of(m, key))
        return value

    def sequence(self, m: _Map, key: str, field: str, min_len: int = 0) -> _Seq:
        value = m[key]
        if not isinstance(value, list):
            self.fail(_join(field, key), f'must be a list, got {_kind(value)}', _line_of(m, key))
        if len(value) < min_len:
            self.fail(_join(field, key), f'must have at least {min_len} entries, got {len(value)}',
                      _line_of(m, key))
        return value

    def point(self, value: Any, field: str, line: Optional[int]) -> tuple[float, float]:
        if (not isinstance(value, list) or len(value) != 2 or any(
                isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c)
                for c in value)):
            self.fail(field, f'must be a point [x, y] of two finite numbers, got {value!r}', line)
        return float(value[0]), float(value[1])

    def polygon(self, value: Any, field: str,
                line: Optional[int]) -> tuple[tuple[float, float], ...]:
        if not isinstance(value, list) or len(value) < 3:
            self.fail(field, f'must be a list of at least 3 points [x, y], got {_kind(value)}',
                      line)
        pts = tuple(self.point(p, f'{field}[{i}]', _item_line(value, i))
                    for i, p in enumerate(value))
        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= _TOL:
            self.fail(field, 'is not a simple polygon of positive area', line)
        if poly.convex_hull.area - poly.area > 1e-9 * max(1.0, poly.area):
            self.fail(field, 'is not convex', line)
        # Counter-clockwise order: the cores rely on it.
        return pts if poly.exterior.is_ccw else pts[::-1]


def _kind(value: Any) -> str:
    if value is None:
        return 'nothing (null)'
    return {bool: 'a boolean', int: 'an integer', float: 'a number', str: 'a string'}.get(
        type(value), 'a list' if isinstance(value, list) else
        'a mapping' if isinstance(value, dict) else type(value).__name__) + (
        f' ({value!r})' if isinstance(value, (bool, str)) else '')


def _join(field: str, key: Any) -> str:
    return f'{field}.{key}' if field else str(key)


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
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        extra = f' (shipped scenarios: {", ".join(shipped_scenarios())})' if '/' not in \
            name_or_path else ''
        raise ScenarioError(source, '', f'no such file{extra}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(source, '', f'cannot be read: {exc}') from None
    try:
        tree = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None) or getattr(exc, 'context_mark', None)
        problem = getattr(exc, 'problem', None) or str(exc)
        raise ScenarioError(source, '', f'invalid YAML: {problem}',
                            mark.line + 1 if mark else None) from None
    return parse_scenario(tree, source)


def parse_scenario(tree: Any, source: str = '<scenario>') -> Scenario:
    """Validate an already loaded tree (as from YAML) into a :class:`Scenario`."""
    r = _Reader(source)
    top = r.mapping(tree, '', 1, _TOP_REQUIRED)
    name = r.string(top, 'name', '')

    ws = r.mapping(top['workspace'], 'workspace', _line_of(top, 'workspace'),
                   ('boundary',), ('obstacles',))
    boundary = r.polygon(ws['boundary'], 'workspace.boundary', _line_of(ws, 'boundary'))
    region = Polygon(boundary)
    obstacles = []
    if 'obstacles' in ws and ws['obstacles'] is not None:
        seq = r.sequence(ws, 'obstacles', 'workspace')
        for i, obs in enumerate(seq):
            field = f'workspace.obstacles[{i}]'
            pts = r.polygon(obs, field, _item_line(seq, i))
            poly = Polygon(pts)
            if not region.buffer(_TOL).contains(poly):
                r.fail(field, 'is not inside the workspace boundary', _item_line(seq, i))
            obstacles.append(pts)
    obstacle_polys = [Polygon(o) for o in obstacles]

    pursuers = []
    seq = r.sequence(top, 'pursuers', '', min_len=1)
    for i, item in enumerate(seq):
        field = f'pursuers[{i}]'
        p = r.mapping(item, field, _item_line(seq, i),
                      ('pose', 'platform_side', 'sensor_radius', 'v_max', 'w_max'), ('name',))
        pose_seq = p['pose']
        if (not isinstance(pose_seq, list) or len(pose_seq) != 3 or any(
                isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c)
                for c in pose_seq)):
            r.fail(f'{field}.pose', f'must be [x, y, theta] of three finite numbers, got '
                   f'{pose_seq!r}', _line_of(p, 'pose'))
        spec = PursuerSpec(
            name=r.string(p, 'name', field) if 'name' in p else f'pursuer_{i}',
            x=float(pose_seq[0]), y=float(pose_seq[1]), theta=float(pose_seq[2]),
            platform_side=r.number(p, 'platform_side', field, lambda v: v > 0, '> 0'),
            sensor_radius=r.number(p, 'sensor_radius', field, lambda v: v > 0, '> 0'),
            v_max=r.number(p, 'v_max', field, lambda v: v > 0, '> 0'),
            w_max=r.number(p, 'w_max', field, lambda v: v > 0, '> 0'))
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
    sensing = Sensing(
        rate=r.number(s, 'rate', 'sensing', lambda v: v > 0, '> 0'),
        noise_sigma=r.number(s, 'noise_sigma', 'sensing', lambda v: v >= 0, '>= 0'),
        p_detect=r.number(s, 'p_detect', 'sensing', lambda v: 0 < v <= 1, 'in (0, 1]'),
        clutter_rate=r.number(s, 'clutter_rate', 'sensing', lambda v: v >= 0, '>= 0'))

    t = r.mapping(top['tracking'], 'tracking', _line_of(top, 'tracking'), ('k_confirm',))
    k_confirm = r.integer(t, 'k_confirm', 'tracking', 1)
    c = r.mapping(top['coverage'], 'coverage', _line_of(top, 'coverage'), ('k',))
    k_coverage = r.integer(c, 'k', 'coverage', 1)
    if k_coverage > len(pursuers):
        r.fail('coverage.k', f'must be <= the number of pursuers ({len(pursuers)}), got '
               f'{k_coverage}', _line_of(c, 'k'))
    cap = r.mapping(top['capture'], 'capture', _line_of(top, 'capture'),
                    ('threshold', 'timeframe'))
    rw = r.mapping(top['rewards'], 'rewards', _line_of(top, 'rewards'), ('w1', 'w2', 'w3'))
    sim = r.mapping(top['simulation'], 'simulation', _line_of(top, 'simulation'),
                    ('duration', 'step', 'seed'))
    step = r.number(sim, 'step', 'simulation', lambda v: 0 < v <= 1.0, 'in (0, 1] s')
    period = 1.0 / sensing.rate
    ratio = period / step
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        r.fail('simulation.step', f'must divide the sensor period 1/sensing.rate = {period:g} s '
               f'a whole number of times, got {step:g}', _line_of(sim, 'step'))
    nonneg = (lambda v: v >= 0, '>= 0')
    return Scenario(
        source=source, name=name, boundary=boundary, obstacles=tuple(obstacles),
        pursuers=tuple(pursuers), targets=targets, sensing=sensing,
        k_confirm=k_confirm, k_coverage=k_coverage,
        capture_threshold=r.number(cap, 'threshold', 'capture', lambda v: v > 0, '> 0'),
        capture_timeframe=r.number(cap, 'timeframe', 'capture', *nonneg),
        w1=r.number(rw, 'w1', 'rewards', *nonneg), w2=r.number(rw, 'w2', 'rewards', *nonneg),
        w3=r.number(rw, 'w3', 'rewards', *nonneg),
        duration=r.number(sim, 'duration', 'simulation', lambda v: v > 0, '> 0'),
        step=step, seed=r.integer(sim, 'seed', 'simulation', 0))


def _parse_targets(r: _Reader, top: _Map, region: Polygon, v_pursuer: float) -> TargetModel:
    t = r.mapping(top['targets'], 'targets', _line_of(top, 'targets'),
                  ('v_min', 'v_max'), ('scripted', 'random'))
    v_max = r.number(t, 'v_max', 'targets', lambda v: v > 0, '> 0')
    if v_max >= v_pursuer:
        r.fail('targets.v_max', f'evader max speed {v_max:g} m/s must be below the slowest '
               f"pursuer's v_max ({v_pursuer:g} m/s), or no target can be caught",
               _line_of(t, 'v_max'))
    v_min = r.number(t, 'v_min', 'targets', lambda v: 0 < v <= v_max,
                     f'in (0, targets.v_max = {v_max:g}]')
    scripted = []
    if t.get('scripted') is not None:
        seq = r.sequence(t, 'scripted', 'targets')
        for i, item in enumerate(seq):
            field = f'targets.scripted[{i}]'
            m = r.mapping(item, field, _item_line(seq, i),
                          ('t_enter', 'entry', 'heading', 'speed'))
            x, y = r.point(m['entry'], f'{field}.entry', _line_of(m, 'entry'))
            heading = r.number(m, 'heading', field)
            entry = ScriptedTarget(
                t_enter=r.number(m, 't_enter', field, lambda v: v >= 0, '>= 0'), x=x, y=y,
                heading=heading,
                speed=r.number(m, 'speed', field, lambda v: v_min <= v <= v_max,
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
        t_start = r.number(m, 't_start', field, lambda v: v >= 0, '>= 0', default=0.0)
        rand = RandomTargets(
            rate=r.number(m, 'rate', field, lambda v: v > 0, '> 0 arrivals per second'),
            max_count=r.integer(m, 'max_count', field, 0), seed=r.integer(m, 'seed', field, 0),
            t_start=t_start,
            t_end=r.number(m, 't_end', field, lambda v: v > t_start, f'> t_start = {t_start:g}',
                           default=math.inf) if 't_end' in m else math.inf)
    return TargetModel(v_min=v_min, v_max=v_max, scripted=tuple(scripted), random=rand)
