"""The end-of-run report: a summary, a figure like the paper's Fig. 4/5, an animation."""

from dataclasses import dataclass
import json
import math
from pathlib import Path

import numpy as np

from mp_bringup.run_data import attribute_detections, detection_events, load_run, RunData
from mp_msgs_py.scenario import Scenario

OBSTACLE_COLOUR = '0.3'
"""Lighter than the planner's figures: the run's paths cross the obstacles' area."""


@dataclass
class Report:
    """The summary (text and a dict written as JSON) and the figure's path."""

    text: str
    summary: dict
    figure: Path


def summarize_run(scenario: Scenario, run: RunData) -> dict:
    """Return the run's figures: targets entered, detected, captured, distances, collisions."""
    gate = max(5.0 * scenario.sensing.noise_sigma, 0.05)
    by_target = attribute_detections(run, gate)
    captures = {c.target_id: c for c in run.captures}
    exits = {e.target_id: e for e in run.exits}
    confirmed = {}
    for _, (t, x, y) in sorted(run.confirmed.items(), key=lambda kv: kv[1][0]):
        # Which target a confirmed track is: the one nearest its estimate then (evaluation).
        near = [(math.hypot(np.interp(t, tr[:, 0], tr[:, 1]) - x,
                            np.interp(t, tr[:, 0], tr[:, 2]) - y), tid)
                for tid, tr in run.targets.items() if tr[0, 0] <= t <= tr[-1, 0] + 1.0]
        if near and min(near)[0] < 1.0:
            confirmed.setdefault(min(near)[1], t)
    targets = []
    for tid, truth in run.targets.items():
        dets = by_target[tid]
        targets.append({
            'confirmed': confirmed.get(tid),
            'id': tid, 'entered': float(truth[0, 0]),
            'first_detection': float(dets[0, 0]) if len(dets) else None,
            'detections': int(len(dets)), 'events': detection_events(dets),
            'captured': captures[tid].stamp if tid in captures else None,
            'captured_by': captures[tid].pursuer if tid in captures else None,
            'left': exits[tid].stamp if tid in exits else None})
    distance = {i: float(np.hypot(*np.diff(p[:, 1:3], axis=0).T).sum()) if len(p) > 1 else 0.0
                for i, p in run.pursuers.items()}
    n_attributed = sum(len(d) for d in by_target.values())
    return {
        'scenario': scenario.name, 'duration': run.end_time,
        'targets_entered': len(run.targets),
        'targets_detected': sum(t['first_detection'] is not None for t in targets),
        'targets_confirmed': len(confirmed),
        'mode_changes': [{'t': t, 'pursuer': i, 'mode': m} for t, i, m in run.modes if t > 0],
        'targets_captured': len(captures), 'targets_left': len(exits),
        'detections': int(len(run.detections)),
        'false_alarms': int(len(run.detections) - n_attributed),
        'collisions': len(run.collisions),
        'distance_driven': distance, 'targets': targets}


def summary_text(s: dict) -> str:
    """Return the summary as the lines printed at the end of a run."""
    lines = [f"summary of {s['scenario']} ({s['duration']:.1f} s simulated):",
             f"  targets: {s['targets_entered']} entered, {s['targets_detected']} detected, "
             f"{s['targets_confirmed']} confirmed, {s['targets_captured']} captured, "
             f"{s['targets_left']} left S",
             f"  detections: {s['detections']} ({s['false_alarms']} not near a target)",
             f"  collisions: {s['collisions']}",
             '  distance driven: ' + ', '.join(
                 f'pursuer_{i} {d:.2f} m' for i, d in s['distance_driven'].items())]

    def at(v):
        return '-' if v is None else f'{v:.2f} s'
    for t in s['targets']:
        by = '' if t['captured_by'] is None else f" by pursuer_{t['captured_by']}"
        lines.append(f"  target_{t['id']}: entered {at(t['entered'])}, first detected "
                     f"{at(t['first_detection'])}, {t['events']} detection events "
                     f"({t['detections']} detections), confirmed {at(t['confirmed'])}, "
                     f"captured {at(t['captured'])}{by}, left {at(t['left'])}")
    for m in s['mode_changes']:
        lines.append(f"  {m['t']:7.2f} s  pursuer_{m['pursuer']}: {m['mode']}")
    return '\n'.join(lines)


def prepare_plotting() -> None:
    """Import what the figures need and render a text once (matplotlib loads its font then).

    Some 0.3-0.5 s, otherwise spent on the first figure: :mod:`mp_bringup.report_ahead`
    calls it in a worker while the run goes. The summary (and the module's import) does not
    need matplotlib: the mission benchmark reads :func:`summarize_run` without it.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import matplotlib.patches  # noqa: F401  (imported for the figures that follow)

    import mp_planner.figures  # noqa: F401
    fig = Figure(figsize=(1, 1))
    fig.text(0.5, 0.5, 'T0 P1: 120 s')
    FigureCanvasAgg(fig).draw()


def draw_run(scenario: Scenario, run: RunData, path: Path) -> None:
    """Draw the run: workspace, obstacles, sensor discs, target tracks, pursuer paths."""
    import matplotlib
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from mp_planner.figures import draw_workspace
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    draw_workspace(ax, scenario, obstacle_colour=OBSTACLE_COLOUR)
    colours = matplotlib.colormaps['tab10'](np.arange(len(scenario.pursuers)) % 10)
    for i, spec in enumerate(scenario.pursuers):
        path_i = run.pursuers.get(i)
        c = colours[i]
        start = (spec.x, spec.y) if path_i is None else path_i[0, 1:3]
        ax.add_patch(Circle(start, spec.sensor_radius, color=c, alpha=0.12))
        ax.add_patch(Circle(start, spec.sensor_radius, fill=False, color=c, lw=1))
        if path_i is not None:
            ax.plot(path_i[:, 1], path_i[:, 2], '-', color=c, lw=1.5)
            ax.add_patch(Circle(path_i[-1, 1:3], spec.sensor_radius, fill=False, color=c,
                                ls='--', lw=1))
        ax.plot(*start, 's', color=c, ms=6)
        ax.annotate(f'P{i}', start, xytext=(4, 4), textcoords='offset points', fontsize=8)
    for tid, truth in run.targets.items():
        ax.plot(truth[:, 1], truth[:, 2], 'r-', lw=1)
        ax.annotate(f'T{tid}', truth[0, 1:3], xytext=(4, -10), textcoords='offset points',
                    color='r', fontsize=8)
        ax.annotate('', truth[-1, 1:3], truth[max(0, len(truth) - 5), 1:3],
                    arrowprops={'arrowstyle': '->', 'color': 'r'})
    if len(run.detections):
        ax.plot(run.detections[:, 2], run.detections[:, 3], '.', color='orange', ms=2,
                label='detections')
    for cap in run.captures:
        ax.plot(cap.x, cap.y, 'x', color='k', ms=10, mew=2)
    for _, _, x, y in run.collisions:
        ax.plot(x, y, '*', color='m', ms=12)
    ax.set_title(f'{scenario.name}: {run.end_time:.0f} s')
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def animate_run(scenario: Scenario, run: RunData, path: Path, frame_step: float = 1.0,
                fps: int = 10) -> int:
    """Write the run as a GIF, one frame per ``frame_step`` sim seconds; return the frames."""
    import matplotlib
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    from mp_planner.figures import draw_workspace
    fig = Figure(figsize=(5, 5), dpi=70)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    draw_workspace(ax, scenario, obstacle_colour=OBSTACLE_COLOUR)
    colours = matplotlib.colormaps['tab10'](np.arange(len(scenario.pursuers)) % 10)
    discs = [ax.add_patch(Circle((p.x, p.y), p.sensor_radius, color=c, alpha=0.2))
             for p, c in zip(scenario.pursuers, colours)]
    trails = [ax.plot([], [], '-', color=c, lw=1.2)[0] for c in colours]
    dots = ax.plot([], [], 's', color='k', ms=4)[0]
    targets = ax.plot([], [], 'o', color='r', ms=5)[0]
    caught = ax.plot([c.x for c in run.captures], [c.y for c in run.captures], 'x', color='k',
                     ms=9, mew=2, visible=False)[0]
    title = ax.set_title('')
    times = np.arange(0.0, run.end_time + 1e-9, frame_step)

    def frame(t: float):
        pts = []
        for i, path in run.pursuers.items():
            upto = path[path[:, 0] <= t + 1e-9]
            if len(upto):
                discs[i].center = tuple(upto[-1, 1:3])
                trails[i].set_data(upto[:, 1], upto[:, 2])
                pts.append(upto[-1, 1:3])
        if pts:
            dots.set_data(*np.array(pts).T)
        now = [tr[np.argmin(abs(tr[:, 0] - t)), 1:3] for tr in run.targets.values()
               if tr[0, 0] <= t <= tr[-1, 0]]
        targets.set_data(*(np.array(now).T if now else ([], [])))
        caught.set_visible(any(c.stamp <= t for c in run.captures))
        title.set_text(f'{scenario.name}: t = {t:5.1f} s')
        return [*discs, *trails, dots, targets, caught, title]

    anim = FuncAnimation(fig, frame, frames=times, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps))
    return len(times)


def write_report(scenario: Scenario, bag: Path | RunData, output: Path,
                 animation: bool = True) -> Report:
    """Write ``summary.json``, ``summary.txt``, ``run.png`` (and ``run.gif``) of a run.

    ``bag`` is the run's bag, or the run itself (from the in-process runner).
    """
    run = bag if isinstance(bag, RunData) else load_run(bag)
    summary = summarize_run(scenario, run)
    text = summary_text(summary)
    (output / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    (output / 'summary.txt').write_text(text + '\n')
    figure = output / 'run.png'
    draw_run(scenario, run, figure)
    if animation:
        animate_run(scenario, run, output / 'run.gif')
    return Report(text, summary, figure)
