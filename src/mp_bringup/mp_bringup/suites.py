"""The mission benchmark's suites: named seed ranges over scenario families.

A *family* fixes everything of a scenario but its random draws: the map, the team (sensor
radii and where the sensors stand), the targets' entry model (the paper's: entry point
uniform along the perimeter, heading uniform over the inward half-circle, speed uniform in
[v_min, v_max], Poisson arrivals at ``rate`` up to ``max_count`` in [0, ``t_end``]), the
sensing, tracking and reward settings, and the run's length. A *suite* is a family and a
range of seeds: scenario ``i`` draws its targets and all its noise with seed ``i``, so two
suites over the same map see the same entries (common random numbers).

Where the sensors stand: the default map keeps the paper scenario's poses (optimised for
P_S^2 with platforms 2 m apart, ``paper.yaml``); every other team or map gets its
placement from :func:`mp_planner.placement.place_sensors` (same constraints), computed
once per family and kept in a cache file, not per scenario. The ``static-random`` baseline
draws a random feasible placement per scenario instead (:func:`random_placement`).
"""

from dataclasses import dataclass, field, replace
import hashlib
import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
from shapely.geometry import Point, Polygon

from mp_msgs_py.scenario import load_scenario, parse_scenario, Scenario
from mp_planner.cspace import free_space
from mp_planner.placement import place_sensors

_PAPER = load_scenario('paper')
PAPER_RADII = tuple(p.sensor_radius for p in _PAPER.pursuers)
PAPER_POSES = tuple((p.x, p.y, p.theta) for p in _PAPER.pursuers)
PLATFORM_SIDE = _PAPER.pursuers[0].platform_side

HEXAGON_RADIUS = math.sqrt(200.0 / (3.0 * math.sqrt(3.0)))
"""Circumradius of the regular hexagon of area 100 m^2 (the square map's area)."""
HEXAGON = tuple((round(HEXAGON_RADIUS * (1.0 + math.cos(k * math.pi / 3.0)), 6),
                 round(HEXAGON_RADIUS * (math.sqrt(0.75) + math.sin(k * math.pi / 3.0)), 6))
                for k in range(6))
"""A non-square convex S: a regular hexagon (flat top and bottom) in the first quadrant."""
HEXAGON_OBSTACLES = (
    ((3.6, 4.8), (4.8, 4.8), (4.8, 5.8), (3.6, 5.8)),
    ((7.6, 2.6), (8.8, 2.9), (8.2, 3.9)),
    ((7.4, 7.4), (8.6, 7.2), (8.8, 8.2), (7.6, 8.4)))


@dataclass(frozen=True)
class Family:
    """Everything of a scenario but the seed (see the module doc)."""

    name: str
    boundary: tuple = tuple(_PAPER.boundary)
    obstacles: tuple = tuple(_PAPER.obstacles)
    radii: tuple = PAPER_RADII
    poses: Optional[tuple] = PAPER_POSES
    """Fixed sensor poses; None: the placement optimiser's (cached per family)."""
    rate: float = 0.03
    """Arrivals per second (Poisson)."""
    max_count: int = 4
    t_end: float = 100.0
    """Arrivals only before this time (s)."""
    duration: float = 180.0
    v_min: float = 0.05
    v_max: float = 0.3
    p_detect: float = 1.0
    clutter_rate: float = 0.0
    k_confirm: int = 3
    k_coverage: int = 2
    weights: tuple = (5.0, 1.0, 1.0)
    margin: float = 2.0
    """Extra distance between platforms of a placement (m), as ``paper.yaml``'s."""

    def placement_key(self) -> str:
        """Return what a placement depends on, hashed: the cache's key."""
        spec = json.dumps([self.boundary, self.obstacles, self.radii, self.k_coverage,
                           self.margin, PLACEMENT_SEED, PLACEMENT_MAXITER])
        return hashlib.sha256(spec.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Suite:
    """A named family and seed range."""

    name: str
    family: Family
    scenarios: int
    """Seeds 0 .. scenarios - 1 (the command's ``--scenarios`` overrides it)."""
    description: str
    first_seed: int = 0

    def seeds(self, count: Optional[int] = None) -> range:
        """Return the suite's seeds, the first ``count`` of them if given."""
        n = self.scenarios if count is None else count
        return range(self.first_seed, self.first_seed + n)


PLACEMENT_SEED = 1
PLACEMENT_MAXITER = 60
"""Differential evolution's seed and generations for a family's placement."""

_DEFAULT = Family('paper')
SUITES = {s.name: s for s in (
    Suite('default', _DEFAULT, 100, "the paper's map and sensors, up to 4 arrivals in 100 s "
          '(0.03/s), 180 s runs'),
    Suite('open', replace(_DEFAULT, name='open', obstacles=()), 10,
          'the same without obstacles'),
    Suite('hexagon', replace(_DEFAULT, name='hexagon', boundary=HEXAGON,
                             obstacles=HEXAGON_OBSTACLES, poses=None), 10,
          'a regular hexagon of the same area with three obstacles, placement optimised'),
    Suite('pursuers-3', replace(_DEFAULT, name='pursuers-3', radii=PAPER_RADII[:3],
                                poses=None), 10,
          '3 pursuers (1.5, 1.25, 1 m), placement optimised'),
    Suite('pursuers-10', replace(_DEFAULT, name='pursuers-10', radii=PAPER_RADII * 2,
                                 poses=None), 10,
          "10 pursuers (the paper's five radii twice), placement optimised"),
    Suite('rate-light', replace(_DEFAULT, name='rate-light', rate=0.01, max_count=2), 10,
          'light arrivals: 0.01/s, at most 2'),
    Suite('rate-heavy', replace(_DEFAULT, name='rate-heavy', rate=0.08, max_count=8), 10,
          'heavy arrivals: 0.08/s, at most 8'),
    Suite('noisy', replace(_DEFAULT, name='noisy', p_detect=0.9, clutter_rate=0.5), 10,
          'P_d 0.9 and 0.5 false alarms per second per sensor'),
    Suite('k-confirm-1', replace(_DEFAULT, name='k-confirm-1', k_confirm=1), 10,
          'a track confirmed at its first event'),
    Suite('k-confirm-2', replace(_DEFAULT, name='k-confirm-2', k_confirm=2), 10,
          'a track confirmed at its second event'),
    Suite('weights-1-1-1', replace(_DEFAULT, name='weights-1-1-1', weights=(1.0, 1.0, 1.0)),
          10, "the paper's reward weights w1 = w2 = w3 = 1 (the default has w1 = 5)"),
    Suite('weights-5-10-1', replace(_DEFAULT, name='weights-5-10-1',
                                    weights=(5.0, 10.0, 1.0)), 10,
          'coverage weighs ten times more: w1 = 5, w2 = 10, w3 = 1'),
)}
"""Every suite by name; ``default`` first (k_confirm 3, 5 pursuers, 0.03/s: the default's)."""


def family_free_space(family: Family):
    """Return C_free of the family's platforms (where a sensor may stand)."""
    rho = PLATFORM_SIDE * math.sqrt(0.5)
    return free_space(family.boundary, family.obstacles, rho)


def optimised_poses(family: Family, cache: Optional[Path] = None) -> tuple:
    """Return the family's sensor poses: its fixed ones, else the optimiser's (cached).

    The cache is a JSON file of ``{placement_key: {"centres": ..., "value": ...}}``; a
    family's placement is computed once and then read back, so a sweep over many scenarios
    (and every worker) uses the same one.
    """
    if family.poses is not None:
        return family.poses
    store: dict = {}
    if cache is not None and cache.is_file():
        store = json.loads(cache.read_text())
    key = family.placement_key()
    if key not in store:
        rho = PLATFORM_SIDE * math.sqrt(0.5)
        result = place_sensors(np.asarray(family.boundary), family_free_space(family),
                               family.radii, [rho] * len(family.radii), family.k_coverage,
                               margin=family.margin, seed=PLACEMENT_SEED,
                               maxiter=PLACEMENT_MAXITER)
        store[key] = {'family': family.name, 'centres': result.centres.tolist(),
                      'value': result.value, 'feasible': result.feasible}
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps(store, indent=1) + '\n')
    return _facing_centre(family, store[key]['centres'])


def random_placement(family: Family, seed: int, tries: int = 100000) -> tuple:
    """Return a random feasible placement: uniform in C_free, platforms apart as optimised.

    Rejection sampling, one sensor at a time (restarting when one cannot be placed), with
    the optimiser's constraints: every centre in C_free, centres at least two platform
    radii plus ``margin`` apart.
    """
    rng = np.random.default_rng([seed, 0x5EED])
    free = family_free_space(family)
    minx, miny, maxx, maxy = free.bounds
    need = 2.0 * PLATFORM_SIDE * math.sqrt(0.5) + family.margin
    for _ in range(tries):
        centres: list = []
        for _ in range(200 * len(family.radii)):
            p = rng.uniform((minx, miny), (maxx, maxy))
            if free.contains(Point(p)) and all(math.hypot(*(p - q)) >= need for q in centres):
                centres.append(p)
                if len(centres) == len(family.radii):
                    return _facing_centre(family, centres)
    raise RuntimeError(f'{family.name}: no random feasible placement found')


def _facing_centre(family: Family, centres: Sequence) -> tuple:
    """Return poses at ``centres``, each heading towards the centroid of S."""
    c = Polygon(family.boundary).centroid
    return tuple((round(float(x), 4), round(float(y), 4),
                  round(math.atan2(c.y - y, c.x - x), 4)) for x, y in centres)


def scenario_tree(family: Family, seed: int, poses: Sequence,
                  duration: Optional[float] = None) -> dict:
    """Return the scenario (as loaded YAML) of ``family`` with seed ``seed``."""
    w1, w2, w3 = family.weights
    return {
        'name': f'{family.name}_{seed}',
        'workspace': {'boundary': [list(p) for p in family.boundary],
                      'obstacles': [[list(p) for p in o] for o in family.obstacles]},
        'pursuers': [{'pose': list(pose), 'platform_side': PLATFORM_SIDE, 'sensor_radius': r,
                      'v_max': 0.5, 'w_max': 1.0} for pose, r in zip(poses, family.radii)],
        'targets': {'v_min': family.v_min, 'v_max': family.v_max,
                    'random': {'rate': family.rate, 'max_count': family.max_count,
                               'seed': seed, 't_start': 0.0, 't_end': family.t_end}},
        'sensing': {'rate': 10.0, 'noise_sigma': 0.05, 'p_detect': family.p_detect,
                    'clutter_rate': family.clutter_rate},
        'tracking': {'k_confirm': family.k_confirm},
        'coverage': {'k': family.k_coverage},
        'capture': {'threshold': 0.25, 'timeframe': 0.5},
        'rewards': {'w1': w1, 'w2': w2, 'w3': w3},
        'simulation': {'duration': family.duration if duration is None else duration,
                       'step': 0.05, 'seed': seed}}


def build_scenario(tree: dict[str, Any]) -> Scenario:
    """Return the validated scenario of a tree made by :func:`scenario_tree`."""
    return parse_scenario(tree, f'<{tree["name"]}>')


@dataclass
class PlacementCache:
    """The families' placements of one sweep, computed at most once each."""

    path: Optional[Path] = None
    _poses: dict = field(default_factory=dict)

    def poses(self, family: Family) -> tuple:
        """Return the family's sensor poses (computing its placement the first time)."""
        if family.name not in self._poses:
            self._poses[family.name] = optimised_poses(family, self.path)
        return self._poses[family.name]
