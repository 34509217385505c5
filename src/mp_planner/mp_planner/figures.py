"""Figures of the planner's geometry: the paper's Fig. 1 and Fig. 2, and a coverage map.

``python -m mp_planner.figures OUTPUT_DIR`` writes all three for the default scenario.
"""

import math
from pathlib import Path
import sys
from typing import Optional, Sequence

from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon as PolygonPatch
import numpy as np

from mp_msgs_py.scenario import load_scenario, Scenario
from mp_planner.coverage import coverage_gains, track_coverage
from mp_planner.cspace import c_obstacles, c_target, free_space, hypothesis_region, polygons
from mp_planner.decomposition import decompose


def draw_workspace(ax, scenario: Scenario, obstacle_colour: str = '0.15') -> None:
    """Draw S and its obstacles, with equal axes in metres just around S."""
    ax.add_patch(PolygonPatch(scenario.boundary, closed=True, fill=False, lw=2, color='k'))
    for obs in scenario.obstacles:
        ax.add_patch(PolygonPatch(obs, closed=True, color=obstacle_colour))
    xs, ys = zip(*scenario.boundary)
    ax.set_xlim(min(xs) - 0.3, max(xs) + 0.3)
    ax.set_ylim(min(ys) - 0.3, max(ys) + 0.3)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')


def figure_decomposition(scenario: Scenario, track: Sequence[Sequence[float]],
                         sensor_radius: float, path: Path) -> None:
    """Fig. 1: C-obstacles, a C-target, the cells (dashed) and the connectivity graph."""
    rho = scenario.pursuers[0].platform_radius
    free = free_space(scenario.boundary, scenario.obstacles, rho)
    region = c_target(hypothesis_region(track, 0.1), sensor_radius)
    d = decompose(free, [region])
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    draw_workspace(ax, scenario)
    for co in c_obstacles(scenario.obstacles, rho):
        ax.add_patch(PolygonPatch(np.asarray(co.exterior.coords), closed=True, color='0.55',
                                  zorder=0))
    for part in polygons(region.intersection(free)):
        ax.add_patch(PolygonPatch(np.asarray(part.exterior.coords), closed=True,
                                  facecolor='none', edgecolor='tab:orange', hatch='//', lw=0))
    for c in d.cells:
        xy = np.asarray(c.polygon.exterior.coords)
        ax.plot(xy[:, 0], xy[:, 1], '--', color='tab:blue', lw=0.5)
    for a, b, data in d.graph.edges(data=True):
        pa, pb, m = d.cells[a].centroid, d.cells[b].centroid, data['midpoint']
        ax.plot([pa[0], m[0], pb[0]], [pa[1], m[1], pb[1]], '-', color='tab:green', lw=0.6)
    for c in d.cells:
        ax.plot(*c.centroid, 'o', ms=2.5, color='tab:orange' if c.label else 'tab:green')
    ax.plot(*np.asarray(track).T, 'r-', lw=2)
    ax.set_title(f'Cells ({len(d.cells)}), graph ({d.graph.number_of_edges()} links), '
                 f'C-target for r = {sensor_radius:g} m')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def figure_cones(boundary: np.ndarray, centres: np.ndarray, radii: Sequence[float],
                 entry: Sequence[float], path: Path) -> None:
    """Fig. 2: the coverage cones of two sensors from one entry point, and their overlap."""
    fig = Figure(figsize=(7, 5))
    ax = fig.subplots()
    frame = ax.add_patch(PolygonPatch(boundary, closed=True, fill=False, lw=2, color='k'))
    b = np.asarray(entry, dtype=float)
    spans = []
    for c, r, colour in zip(centres, radii, ['tab:blue', 'tab:red']):
        ax.add_patch(Circle(c, r, color=colour, alpha=0.2))
        v = np.asarray(c) - b
        phi, alpha = math.atan2(v[1], v[0]), math.asin(r / np.hypot(*v))
        spans.append((phi - alpha, phi + alpha))
        for ang in (phi - alpha, phi + alpha):
            line, = ax.plot([b[0], b[0] + 20 * math.cos(ang)],
                            [b[1], b[1] + 20 * math.sin(ang)], color=colour, lw=1)
            line.set_clip_path(frame)
    lo, hi = max(s[0] for s in spans), min(s[1] for s in spans)
    if hi > lo:
        ang = np.linspace(lo, hi, 30)
        cone, = ax.fill(np.r_[b[0], b[0] + 20 * np.cos(ang)],
                        np.r_[b[1], b[1] + 20 * np.sin(ang)], color='tab:purple', alpha=0.3,
                        label=f'2-coverage cone: {hi - lo:.3f} rad')
        cone.set_clip_path(frame)
        ax.legend(loc='upper right')
    ax.plot(*b, 'ko')
    xs, ys = boundary[:, 0], boundary[:, 1]
    ax.set_xlim(xs.min() - 0.3, xs.max() + 0.3)
    ax.set_ylim(ys.min() - 0.3, ys.max() + 0.3)
    ax.set_aspect('equal')
    ax.set_title(f'Coverage cones from entry point ({b[0]:g}, {b[1]:g}); '
                 f'P_S^2 = {track_coverage(boundary, centres, radii, 2, tol=1e-5):.4f}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def figure_heat_map(scenario: Scenario, moving: int, path: Path, k: Optional[int] = None,
                    resolution: float = 0.1) -> None:
    """P_S^k as pursuer ``moving``'s sensor sweeps S, the others where the scenario has them."""
    k = k or scenario.k_coverage
    boundary = np.asarray(scenario.boundary)
    centres = np.array([(p.x, p.y) for p in scenario.pursuers])
    radii = np.array([p.sensor_radius for p in scenario.pursuers])
    xs = np.arange(boundary[:, 0].min(), boundary[:, 0].max() + 1e-9, resolution)
    ys = np.arange(boundary[:, 1].min(), boundary[:, 1].max() + 1e-9, resolution)
    gx, gy = np.meshgrid(xs, ys)
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    now = track_coverage(boundary, centres, radii, k, panels_per_metre=2.0)
    value = now + coverage_gains(boundary, centres, radii, k, moving, grid)
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    im = ax.pcolormesh(xs, ys, value.reshape(gy.shape), shading='auto', cmap='viridis')
    fig.colorbar(im, ax=ax, label=f'P_S^{k}')
    draw_workspace(ax, scenario)
    for i, (c, r) in enumerate(zip(centres, radii)):
        if i != moving:
            ax.add_patch(Circle(c, r, fill=False, color='w', lw=1))
    ax.set_title(f'P_S^{k} as pursuer_{moving} moves (others fixed; now {now:.3f})')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: Optional[list[str]] = None) -> int:
    """Write the three figures for the default scenario into a folder."""
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else 'output/figures')
    out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario('paper')
    figure_decomposition(sc, [(0.0, 3.0), (10.0, 6.0)], 1.0, out / 'fig1_decomposition.png')
    figure_cones(np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float),
                 np.array([[4.0, 2.5], [7.0, 3.5]]), [1.0, 1.25], [0.0, 1.5],
                 out / 'fig2_cones.png')
    figure_heat_map(sc, 4, out / 'coverage_heat_map.png')
    print(f'wrote {out}/fig1_decomposition.png, fig2_cones.png, coverage_heat_map.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
