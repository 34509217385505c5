"""Planner benchmarks: figures printed, ratios measured side by side in one run.

    .venv/bin/python benchmarks/bench_planner.py [--quick]

1. P_S^k evaluations per second, n = 5 and n = 50 sensors.
2. Time to 1e-3 accuracy: exact (tolerance mode) vs Monte Carlo (standard error 1e-3).
3. Decomposition time and cell count as obstacle vertices grow (10^2 .. 10^4), fitted
   growth exponent; and against a plain 8-connected grid A* at 5 cm on the same map.
4. A full replan of the paper's scenario (decompositions, graphs, rewards, channels, five
   pursuers).
5. The weights' effect on the channels.
6. The planner's replans over the default run.
7. Coverage gains over a decomposition's cells: the plain rule and the one with the
   crossings, against exact differences.
8. Placement: P_S^2 over seeds, and its time.
Medians of repeats; the machine is shared, so compare ratios, not absolute times.
"""

import argparse
import heapq
import math
import statistics
import time

import networkx as nx
import numpy as np
import shapely

from mp_msgs_py.scenario import load_scenario
from mp_planner.channel import channel_waypoints, smooth_waypoints, Weights
from mp_planner.coverage import coverage_monte_carlo, track_coverage
from mp_planner.cspace import free_space, planning_free_space
from mp_planner.decomposition import decompose
from mp_planner.replan import plan_detection, PursuerState, TrackHypothesis


def timed(fn, repeat: int) -> tuple[float, object]:
    """Return the median wall time of ``repeat`` calls and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def bench_coverage(quick: bool) -> None:
    """Print P_S^k evaluation rates and the exact-vs-Monte-Carlo comparison."""
    print('1. P_S^k evaluations per second (k = 2; 4 Gauss nodes a panel, panels split at '
          "the circles' crossings)")
    rng = np.random.default_rng(0)
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    for n in (5, 50):
        centres = rng.uniform(0.5, 9.5, (n, 2))
        radii = rng.uniform(0.5, 1.5, n)
        reps = 20 if quick else 100
        rates = []
        for label, kwargs in (('4 panels/m', {}), ('1 panel/m', {'panels_per_metre': 1.0}),
                              ('tol 1e-7', {'tol': 1e-7})):
            t, _ = timed(lambda c=centres, r=radii, kw=kwargs: track_coverage(
                square, c, r, 2, **kw), reps if 'tol' not in kwargs else max(3, reps // 10))
            rates.append(f'{label}: {1 / t:6.0f}/s ({t * 1e3:.2f} ms)')
        print(f'   n = {n:2d}: ' + ', '.join(rates))
    print('2. Time to 1e-3 accuracy, exact vs Monte Carlo (paper radii, random placement)')
    centres = rng.uniform(1, 9, (5, 2))
    radii = np.array([1.5, 1.25, 1, 1, 1])
    reference = track_coverage(square, centres, radii, 2, tol=1e-9)
    samples = int(math.ceil(reference * (1 - reference) / 1e-6))
    # Side by side, in alternating rounds: the machine's load changes both alike. The exact
    # value: the 1 panel/m rule (stated error bound 5e-4), and the tolerance mode at 1e-3.
    ratios, exacts, tols, mcs = [], [], [], []
    for r in range(3 if quick else 7):
        t_exact, exact = timed(lambda: track_coverage(square, centres, radii, 2,
                                                      panels_per_metre=1.0), 5)
        t_tol, exact_tol = timed(lambda: track_coverage(square, centres, radii, 2, tol=1e-3),
                                 3)
        t_mc, (est, err) = timed(lambda r=r: coverage_monte_carlo(
            square, centres, radii, 2, samples, np.random.default_rng(r)), 1)
        ratios.append(t_mc / t_exact)
        exacts.append(t_exact)
        tols.append(t_tol)
        mcs.append(t_mc)
    print(f'   exact, 1 panel/m: median {statistics.median(exacts) * 1e3:.2f} ms, error '
          f'{abs(exact - reference):.1e}; tolerance mode 1e-3: median '
          f'{statistics.median(tols) * 1e3:.1f} ms, error {abs(exact_tol - reference):.1e}')
    print(f'   Monte Carlo: {samples} tracks, median {statistics.median(mcs) * 1e3:.1f} ms, '
          f'error {abs(est - reference):.1e} (std. error {err:.1e})')
    print(f'   ratio: exact is {statistics.median(ratios):.0f}x faster at equal accuracy '
          f'(median of {len(ratios)} rounds; {min(ratios):.0f}x to {max(ratios):.0f}x)')


def bench_gains(quick: bool) -> None:
    """Print the planner's coverage gains against exact differences, and their cost."""
    from mp_planner.coverage import (
        exact_gains,
        gains_from_intervals,
        heading_intervals,
        perimeter_rule,
    )
    from mp_planner.cspace import hypothesis_c_target
    print('7. Coverage gains of one pursuer over the cells of a decomposition (paper '
          'scenario, two tracks, 1 panel/m)')
    sc, boundary, free, pursuers, tracks = paper_replan_inputs()
    centres = np.array([(p.x, p.y) for p in pursuers])
    radii = np.array([p.sensor_radius for p in pursuers])
    d = decompose(free, [hypothesis_c_target(t.points, t.half_width, 1.0) for t in tracks])
    cand = np.array([c.centroid for c in d.cells])
    rule = perimeter_rule(boundary, 1.0)
    lo, hi = heading_intervals(boundary, rule, centres, radii)
    c_lo, c_hi = heading_intervals(boundary, rule, cand, np.full(len(cand), 1.0))
    now = track_coverage(boundary, centres, radii, sc.k_coverage, panels_per_metre=1.0)
    reps = 10 if quick else 30
    t_plain, plain = timed(lambda: gains_from_intervals(rule, lo, hi, sc.k_coverage, 2, c_lo,
                                                        c_hi), reps)
    t_exact, exact = timed(lambda: exact_gains(
        boundary, rule, centres, radii, sc.k_coverage, 2, cand, c_lo, c_hi,
        sensor_intervals=(lo, hi), now=now), reps)
    t_sweep, _ = timed(lambda: heading_intervals(boundary, rule, cand, np.full(len(cand), 1.0)),
                       reps)
    truth_now = track_coverage(boundary, centres, radii, sc.k_coverage, tol=1e-9)
    truth = []
    for c in cand:
        moved = centres.copy()
        moved[2] = c
        truth.append(track_coverage(boundary, moved, radii, sc.k_coverage, tol=1e-9) - truth_now)
    truth = np.array(truth)
    print(f"   {len(cand)} cells: the plain rule (the planner's gains_from_intervals) "
          f'{t_plain * 1e3:.2f} ms, largest error {np.abs(plain - truth).max():.1e}; with the '
          f'crossings (exact_gains) {t_exact * 1e3:.2f} ms, largest error '
          f"{np.abs(exact - truth).max():.1e}; the cells' sweep (cached by the planner) "
          f'{t_sweep * 1e3:.2f} ms')


def bench_placement(quick: bool) -> None:
    """Print place_sensors' values over seeds and its time."""
    from mp_planner.placement import place_sensors
    print('8. Placement (place_sensors, default settings): P_S^2 over seeds, and time')
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    radii = np.array([1.5, 1.25, 1, 1, 1])
    rho = 0.25 / math.sqrt(2.0)
    sc = load_scenario('paper')
    maps = (('empty 10 m x 10 m, margin 0.1 m', square, free_space(square, [], rho), 0.1),
            ('paper map, margin 2 m', np.asarray(sc.boundary), free_space(
                sc.boundary, sc.obstacles, rho), 2.0))
    for label, boundary, free, margin in maps:
        values, times = [], []
        for seed in range(2 if quick else 5):
            t = time.perf_counter()
            result = place_sensors(boundary, free, radii, np.full(5, rho), 2, margin=margin,
                                   seed=seed)
            times.append(time.perf_counter() - t)
            values.append(result.value)
        print(f'   {label}: seeds 0..{len(values) - 1}: ' +
              ', '.join(f'{v:.4f}' for v in values) +
              f' (spread {max(values) - min(values):.4f}); median {statistics.median(times):.1f}'
              f' s each')


def obstacle_field(count: int, rng: np.random.Generator) -> tuple[list, float]:
    """``count`` hexagons on a jittered lattice (disjoint), in a square scaled to fit them."""
    side = math.ceil(math.sqrt(count))
    size = side * 2.0
    obs = []
    for i in range(count):
        cx = 1.0 + 2.0 * (i % side) + rng.uniform(-0.3, 0.3)
        cy = 1.0 + 2.0 * (i // side) + rng.uniform(-0.3, 0.3)
        r = rng.uniform(0.3, 0.6)
        a0 = rng.uniform(0, math.pi)
        obs.append([(cx + r * math.cos(a0 + k * math.pi / 3), cy + r * math.sin(a0 + k * math.pi
                     / 3)) for k in range(6)])
    return obs, size


def grid_astar(free, start, goal, resolution: float) -> tuple[float, int]:
    """Shortest 8-connected path on a raster of ``free`` (cell centres inside)."""
    minx, miny, maxx, maxy = free.bounds
    xs = np.arange(minx + resolution / 2, maxx, resolution)
    ys = np.arange(miny + resolution / 2, maxy, resolution)
    gx, gy = np.meshgrid(xs, ys)
    ok = shapely.contains_xy(free, gx, gy)
    h, w = ok.shape

    def cell(p):
        return (int((p[1] - miny) / resolution), int((p[0] - minx) / resolution))
    s, g = cell(start), cell(goal)
    dist = {s: 0.0}
    heap = [(0.0, s)]
    moves = [(di, dj, math.hypot(di, dj) * resolution) for di in (-1, 0, 1)
             for dj in (-1, 0, 1) if di or dj]
    expanded = 0
    while heap:
        f, u = heapq.heappop(heap)
        if u == g:
            return dist[u], expanded
        expanded += 1
        du = dist[u]
        if f - math.hypot((u[0] - g[0]), (u[1] - g[1])) * resolution > du + 1e-12:
            continue
        for di, dj, c in moves:
            v = (u[0] + di, u[1] + dj)
            if 0 <= v[0] < h and 0 <= v[1] < w and ok[v] and du + c < dist.get(v, math.inf):
                dist[v] = du + c
                heapq.heappush(heap, (du + c + math.hypot(v[0] - g[0], v[1] - g[1])
                                      * resolution, v))
    return math.inf, expanded


def bench_decomposition(quick: bool) -> None:
    """Print decomposition growth and the comparison with grid A*."""
    print('3. Decomposition as obstacle vertices grow (hexagons grown by a 0.18 m platform)')
    rng = np.random.default_rng(2)
    counts = [17, 50, 167, 500, 1667] if not quick else [17, 50, 167]
    nus, times = [], []
    for count in counts:
        obs, size = obstacle_field(count, rng)
        boundary = [(0, 0), (size, 0), (size, size), (0, size)]
        free = free_space(boundary, obs, 0.18, quad_segs=1)
        nu = sum(len(p.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in p.interiors)
                 for p in getattr(free, 'geoms', [free]))
        t, d = timed(lambda f=free: decompose(f), 3 if count < 1000 else 1)
        nus.append(nu)
        times.append(t)
        print(f'   nu = {nu:6d} vertices: {t * 1e3:8.1f} ms, {len(d.cells):6d} cells '
              f'({len(d.cells) / nu:.2f} per vertex), {d.links.number_of_edges()} links')
    slope = np.polyfit(np.log(nus), np.log(times), 1)[0]
    print(f'   fitted growth exponent: time ~ nu^{slope:.2f} (target <= 1.3)')
    sc = load_scenario('paper')
    free = planning_free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    start, goal = (0.5, 0.5), (9.3, 9.4)

    def cells_query():
        d = decompose(free)
        a, b = d.locate(*start), d.locate(*goal)

        def h(u, v):
            return math.dist(d.cells[u].centroid, d.cells[v].centroid)
        for u, v, data in d.graph.edges(data=True):
            data['w'] = h(u, v)
        path = nx.astar_path(d.graph, a, b, heuristic=h, weight='w')
        raw = [start, *channel_waypoints(d.graph, path), goal]
        smooth = [start, *smooth_waypoints(d.free, start, raw[1:])]
        return tuple(sum(math.dist(p, q) for p, q in zip(pts, pts[1:])) for pts in (raw, smooth))
    t_cells, length_cells = timed(cells_query, 5)
    t_grid, (length_grid, expanded) = timed(lambda: grid_astar(free, start, goal, 0.05),
                                            1 if quick else 3)
    print(f'   paper map, (0.5, 0.5) -> (9.3, 9.4): cells (decompose + A*) '
          f'{t_cells * 1e3:.1f} ms, path {length_cells[0]:.2f} m through the midpoints, '
          f'{length_cells[1]:.2f} m smoothed; grid A* 5 cm '
          f'{t_grid * 1e3:.0f} ms ({expanded} cells expanded), path {length_grid:.2f} m; '
          f'ratio {t_grid / t_cells:.0f}x')


def paper_replan_inputs():
    """Return the paper scenario, its free space, pursuers and two tracks."""
    sc = load_scenario('paper')
    free = planning_free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    pursuers = [PursuerState(p.x, p.y, p.sensor_radius) for p in sc.pursuers]
    tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.1),
              TrackHypothesis(1, ((10.0, 8.6), (0.0, 2.6)), 0.1)]
    return sc, np.asarray(sc.boundary), free, pursuers, tracks


def bench_replan(quick: bool) -> None:
    """Print the median full replan time for 0, 1 and 2 tracks."""
    print('4. Full replan, paper scenario, five pursuers')
    sc, boundary, free, pursuers, tracks = paper_replan_inputs()
    for m in (0, 1, 2):
        t, plans = timed(lambda m=m: plan_detection(
            boundary, free, pursuers, tracks[:m], sc.k_coverage, Weights()),
            10 if quick else 30)
        print(f'   {m} partially observed tracks: median {t * 1e3:.1f} ms (target <= 50 ms); '
              f'cells per pursuer {[len(p.decomposition.cells) for p in plans]}')


def bench_weights() -> None:
    """Print how the weights change the channels."""
    print('5. Effect of the weights (paper scenario, two partially observed tracks)')
    sc, boundary, free, pursuers, tracks = paper_replan_inputs()
    for w in (Weights(1, 1, 1), Weights(3, 1, 1), Weights(1, 10, 1), Weights(1, 1, 0.2),
              Weights(0, 1, 1)):
        plans = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage, w)
        moving = [p for p in plans if len(p.channel.cells) > 1]
        observe = sum(len(p.channel.credited) for p in plans)
        length = sum(p.channel.length for p in plans)
        print(f'   w = ({w.w1:g}, {w.w2:g}, {w.w3:g}): {len(moving)} pursuers move, '
              f'{observe} observations credited, {length:.2f} m planned, rewards '
              f'{[round(p.channel.reward, 3) for p in plans]}')


def bench_run_replans() -> None:
    """Print the planner's replan times over the default run, with and without the cache."""
    import statistics

    from mp_bringup.runner import run_in_process, StageConfigs
    from mp_planner.stage import PlannerConfig
    print("6. The planner's replans over the default run (in-process runner, same run)")
    sc = load_scenario('paper')
    for cached in (True, False):
        times: list[tuple[float, int]] = []

        def timed(stage, ports, t, seconds, box, times=times):
            if stage == 'planner' and box:  # a replan (the stage answers at once otherwise)
                times.append((seconds, ports.last.hypotheses))
        configs = StageConfigs(planner=PlannerConfig(cell_cache=16 if cached else 0))
        run = run_in_process(sc, configs, on_stage=timed)
        by_h = {}
        for dt, h in times:
            by_h.setdefault(h, []).append(dt)
        figures = ', '.join(f'{h} hypotheses: median {statistics.median(v) * 1e3:.1f} ms '
                            f'({len(v)} replans)' for h, v in sorted(by_h.items()))
        print(f'   {"with" if cached else "without"} the cell cache: all {len(times)} replans '
              f'median {statistics.median(dt for dt, _ in times) * 1e3:.1f} ms, max '
              f'{max(dt for dt, _ in times) * 1e3:.1f} ms; {figures}; '
              f'{len(run.captures)} captures')


def main() -> None:
    """Run every benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer sizes and repeats')
    args = parser.parse_args()
    bench_coverage(args.quick)
    bench_decomposition(args.quick)
    bench_replan(args.quick)
    bench_weights()
    bench_run_replans()
    bench_gains(args.quick)
    bench_placement(args.quick)


if __name__ == '__main__':
    main()
