"""The mission benchmark's tables and figures, from its rows (:mod:`mp_bringup.benchmark`).

Fractions are of targets (all targets that entered S within the run, pooled over the
scenarios) with Wilson's 95% interval; means are over runs (or over captures) with
Student's t interval; captured / bound is the ratio of total captures to the clairvoyant
assignment bound's on the same scenarios, with a bootstrap interval over the scenarios
(:mod:`mp_bringup.intervals`). The check of the coverage model compares, on the detection-
only runs, the fraction of targets seen by at least k sensors over their whole crossing
with the mean predicted P_S^k of their placements (a z score with the Poisson-binomial
standard error).
"""

from collections import defaultdict
from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Iterable, Optional, Sequence

from matplotlib.figure import Figure
import numpy as np

from mp_bringup.intervals import bootstrap_ratio, mean_t, wilson, Z95
from mp_bringup.strategies import STRATEGIES
from mp_bringup.suites import SUITES

BEGIN = '<!-- mission benchmark: made by mission_benchmark --readme README.md -->'
END = '<!-- end of the mission benchmark -->'
SECTION = '## Mission benchmark'
AFTER = "## The main job: the paper's run"
BOUND = 'clairvoyant'
CAPTURING = ('paper', 'greedy', 'clairvoyant', 'entry-bound')
"""The strategies that capture (the static ones are detection only)."""
SPEED_BINS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)


@dataclass
class Summary:
    """The figures of one strategy on one suite."""

    suite: str
    strategy: str
    runs: int
    targets: int
    detected: tuple
    confirmed: tuple
    captured: tuple
    ratio: tuple
    time_to_capture: tuple
    distance: tuple
    collisions: tuple
    collisions_total: int
    pursuits: int
    false_pursuits: int
    wall: tuple
    simulated: bool
    chased: int = 0
    """Captures by a pursuer that was pursuing the target (the others are targets that ran
    into a robot: the sim's capture rule does not ask why a pursuer is near)."""


def _group(rows: Iterable[dict]) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for row in rows:
        out[(row['suite'], row['strategy'])].append(row)
    return out


def summarize(rows: Sequence[dict]) -> dict[tuple[str, str], Summary]:
    """Return the figures of every (suite, strategy) among ``rows``."""
    groups = _group(rows)
    out = {}
    for (suite, strategy), group in groups.items():
        targets = [t for r in group for t in r['targets']]
        n = len(targets)
        simulated = STRATEGIES[strategy].bound is None
        bound = {r['seed']: r for r in groups.get((suite, BOUND), [])}
        paired = [r for r in group if r['seed'] in bound]
        caught = sum(t['captured'] is not None for t in targets)
        out[(suite, strategy)] = Summary(
            suite, strategy, len(group), n,
            wilson(sum(t.get('events', 0) >= 1 for t in targets), n) if simulated else None,
            wilson(sum(t.get('confirmed') is not None for t in targets), n)
            if simulated else None,
            wilson(caught, n),
            bootstrap_ratio([_caught(r) for r in paired], [_caught(bound[r['seed']])
                                                           for r in paired]),
            mean_t([t['captured'] - t['entered'] for t in targets
                    if t['captured'] is not None]),
            mean_t([r['distance'] for r in group]) if simulated else None,
            mean_t([r['collisions'] for r in group]) if simulated else None,
            sum(r.get('collisions', 0) for r in group),
            sum(len(r.get('pursuits', ())) for r in group),
            sum(r.get('false_pursuits', 0) for r in group),
            mean_t([r['wall'] for r in group]), simulated,
            sum(_chased(r) for r in group) if simulated else caught)
    return out


def _chased(row: dict) -> int:
    """Return the captures of a run made by a pursuer pursuing that target."""
    return sum(1 for t in row['targets'] if t['captured'] is not None and any(
        p['pursuer'] == t['captured_by'] and p['target'] == t['id'] and p['t'] <= t['captured']
        for p in row.get('pursuits', ())))


def _caught(row: dict) -> int:
    return sum(t['captured'] is not None for t in row['targets'])


def model_check(rows: Sequence[dict]) -> list[dict]:
    """Return, per (suite, detection-only strategy, k), measured against predicted P_S^k."""
    out = []
    for (suite, strategy), group in sorted(_group(rows).items()):
        if not STRATEGIES[strategy].detection_only:
            continue
        for k in (1, 2, 3):
            pairs = [(t['sensors_all'], t.get('events_all', 0), r['predicted'][str(k)])
                     for r in group for t in r['targets'] if t['left'] is not None]
            if not pairs:
                continue
            seen = np.array([p[0] for p in pairs])
            events = np.array([p[1] for p in pairs])
            pred = np.array([p[2] for p in pairs])
            n = len(pairs)
            measured = wilson(int((seen >= k).sum()), n)
            se = math.sqrt(float((pred * (1 - pred)).sum())) / n
            z = (measured[0] - pred.mean()) / se if se > 0 else math.nan
            out.append({'suite': suite, 'strategy': strategy, 'k': k, 'targets': n,
                        'predicted': float(pred.mean()), 'se': se, 'measured': measured,
                        'z': z, 'events': wilson(int((events >= k).sum()), n)})
    return out


def _pct(w: Optional[tuple]) -> str:
    if w is None:
        return '—'
    p, lo, hi = w
    return '—' if math.isnan(p) else f'{100 * p:.0f}% ({100 * lo:.0f}-{100 * hi:.0f})'


def _mean(m: Optional[tuple], fmt: str = '.1f') -> str:
    if m is None or math.isnan(m[0]):
        return '—'
    if math.isnan(m[1]):
        return f'{m[0]:{fmt}}'
    return f'{m[0]:{fmt}} ({m[1]:{fmt}}-{m[2]:{fmt}})'


def _count(w: Optional[tuple], n: int) -> str:
    return '—' if w is None else f'{round(w[0] * n)}/{n}'


def tables(rows: Sequence[dict], info: dict) -> str:
    """Return the benchmark's tables (Markdown) and how they were measured."""
    s = summarize(rows)
    suites = [name for name in SUITES if any(k[0] == name for k in s)]
    strategies = [name for name in STRATEGIES if any(k[1] == name for k in s)]
    lines = []
    walls = [r['wall'] for r in rows]
    sweeps = info.get('sweeps') or []
    made = defaultdict(int)
    for r in rows:
        made[r.get('commit', 'unrecorded')] += 1
    lines.append(
        f"Tables made at commit `{info.get('commit')}` on {info.get('cores')} cores "
        f"({info.get('processor')}, {info.get('platform')}), Python {info.get('python')}: "
        f"{len(rows)} rows of {info.get('jobs')} jobs, {sum(walls) / 60:.1f} min of run time "
        f"(the sum of each job's wall time); the sweep's wall time: "
        + (f"{sum(s['elapsed'] for s in sweeps) / 60:.1f} min over {len(sweeps)} "
           f"invocation(s) that ran jobs ({sum(s['pending'] for s in sweeps)} pending at "
           f"their starts; workers: {', '.join(sorted({str(s['workers']) for s in sweeps}))})"
           if sweeps else 'not logged') + '. Rows by the commit that made them: '
        + ', '.join(f'`{c}` {n}' for c, n in sorted(made.items(), key=lambda kv: -kv[1]))
        + '.' + (f" {info['stale']} of the rows were made for an earlier definition of their "
                 "job (a strategy's parameters since changed)." if info.get('stale') else ''))
    if suites:
        lines += _detail_table(s, suites[0], strategies)
    if len(suites) > 1:
        lines += _suite_table(s, suites, strategies)
        lines += ['', 'The other suites in detail:']
    for suite in suites[1:]:
        lines += ['', f'`{suite}` ({SUITES[suite].description}; {_runs(s, suite)} scenarios): '
                  + '; '.join(_brief(st, x) for st in strategies
                              if (x := s.get((suite, st))) is not None) + '.']
    checks = model_check(rows)
    if checks:
        lines += ['', 'The coverage model against the detection-only runs (targets that '
                  'crossed S completely; measured: seen by at least k sensors, Wilson 95%; '
                  'the tracker needs 5 detections for an event, so its events count less):',
                  '', '| suite | strategy | k | targets | predicted P_S^k | measured | z '
                  '| agrees (abs z <= 1.96) | >= k tracker events |',
                  '| --- | --- | ---: | ---: | --- | --- | ---: | --- | --- |']
        for c in checks:
            lines.append(f"| `{c['suite']}` | `{c['strategy']}` | {c['k']} | {c['targets']} | "
                         f"{c['predicted']:.3f} (se {c['se']:.3f}) | {_pct(c['measured'])} | "
                         f"{c['z']:+.2f} | {'yes' if abs(c['z']) <= Z95 else 'no'} | "
                         f"{_pct(c['events'])} |")
    return '\n'.join(lines)


def _detail_table(s: dict, suite: str, strategies: list[str]) -> list[str]:
    lines = ['', f'**Suite `{suite}`** ({SUITES[suite].description}; {_runs(s, suite)} '
             'scenarios):', '',
             '| strategy | targets | detected | confirmed | captured | captured / bound '
             '| entry to capture (s) | distance per run (m) | collisions per run '
             '| false pursuits | wall per run (s) |',
             '| --- | ---: | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for strategy in strategies:
        x = s.get((suite, strategy))
        if x is None:
            continue
        lines.append(
            f'| `{strategy}` | {x.targets} | {_pct(x.detected)} | {_pct(x.confirmed)} | '
            f'{_count(x.captured, x.targets)}: {_pct(x.captured)}'
            + (f', {x.chased} pursued' if x.simulated else '') + ' | '
            f'{_mean(x.ratio, ".2f")} | {_mean(x.time_to_capture)} | '
            f'{_mean(x.distance)} | {_mean(x.collisions, ".2f")} | '
            + (f'{x.false_pursuits} of {x.pursuits}' if x.simulated else '—')
            + f' | {_mean(x.wall)} |')
    return lines


def _brief(strategy: str, x: Summary) -> str:
    out = f'`{strategy}` captured {_count(x.captured, x.targets)} {_pct(x.captured)}'
    if x.simulated and not STRATEGIES[strategy].detection_only:
        out += f' ({x.chased} pursued)'
    if x.simulated:
        out += f', detected {_pct(x.detected)}'
    if x.simulated and not STRATEGIES[strategy].detection_only:
        out += (f', confirmed {_pct(x.confirmed)}, {x.false_pursuits} false of {x.pursuits} '
                f'pursuits, {x.collisions_total} collisions')
    return out


def _runs(s: dict, suite: str) -> str:
    counts = sorted({x.runs for k, x in s.items() if k[0] == suite})
    return '/'.join(map(str, counts))


def _suite_table(s: dict, suites: list[str], strategies: list[str]) -> list[str]:
    shown = [st for st in strategies if st in CAPTURING]
    out = ['', 'Capture fraction per suite (Wilson 95%; scenarios per suite in brackets), '
           "and the paper's captures over the bound's:", '',
           '| suite | ' + ' | '.join(f'`{st}`' for st in shown) + ' | paper / bound |',
           '| --- |' + ' --- |' * (len(shown) + 1)]
    for suite in suites:
        cells = [_pct(x.captured) if (x := s.get((suite, st))) else '—' for st in shown]
        paper = s.get((suite, 'paper'))
        out.append(f'| `{suite}` ({_runs(s, suite)}) | ' + ' | '.join(cells) + ' | '
                   + (_mean(paper.ratio, '.2f') if paper else '—') + ' |')
    return out


def figures(rows: Sequence[dict], folder: Path) -> list[Path]:
    """Write the benchmark's figures into ``folder``; return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    s = summarize(rows)
    out = [_by_suite(s, folder / 'capture_by_suite.png'),
           _conditions(s, rows, folder / 'capture_vs_conditions.png')]
    checks = model_check(rows)
    if checks:
        out.append(_model(checks, folder / 'model_check.png'))
    return out


def _errorbar(ax, x, w, **kw) -> None:
    ok = [(xi, wi) for xi, wi in zip(x, w) if wi is not None and not math.isnan(wi[0])]
    if not ok:
        return
    xs, ws = zip(*ok)
    p = np.array([wi[0] for wi in ws])
    low, high = np.array([wi[1] for wi in ws]), np.array([wi[2] for wi in ws])
    ax.errorbar(xs, p, yerr=np.maximum([p - low, high - p], 0.0), capsize=3,
                **kw)


def _by_suite(s: dict, path: Path) -> Path:
    suites = [name for name in SUITES if any(k[0] == name for k in s)]
    shown = [st for st in CAPTURING if any(k[1] == st for k in s)]
    fig = Figure(figsize=(max(6.0, 0.8 * len(suites) + 2), 4.2))
    ax = fig.subplots()
    for j, st in enumerate(shown):
        offset = (j - (len(shown) - 1) / 2) * 0.15
        _errorbar(ax, [i + offset for i in range(len(suites))],
                  [s[(su, st)].captured if (su, st) in s else None for su in suites],
                  fmt='o', label=st, ms=5)
    ax.set_xticks(range(len(suites)), suites, rotation=35, ha='right')
    ax.set_ylabel('targets captured (fraction, 95% Wilson)')
    ax.set_ylim(0, 1.02)
    ax.grid(axis='y', alpha=0.3)
    ax.legend(fontsize=8, ncol=len(shown), loc='lower center', bbox_to_anchor=(0.5, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _conditions(s: dict, rows: Sequence[dict], path: Path) -> Path:
    """Capture fraction as the team, the arrival rate and the target speed vary."""
    shown = [st for st in CAPTURING if any(k[1] == st for k in s)]
    fig = Figure(figsize=(12, 3.8))
    axes = fig.subplots(1, 3, sharey=True)
    panels = [('pursuers', [('pursuers-3', '3'), ('default', '5'), ('pursuers-10', '10')]),
              ('arrivals per second (at most)', [('rate-light', '0.01 (2)'),
                                                 ('default', '0.03 (4)'),
                                                 ('rate-heavy', '0.08 (8)')])]
    # Categorical positions, each strategy shifted a little so that equal values stay seen.
    dodge = {st: (j - (len(shown) - 1) / 2) * 0.08 for j, st in enumerate(shown)}
    for ax, (label, points) in zip(axes, panels):
        for st in shown:
            _errorbar(ax, [i + dodge[st] for i in range(len(points))],
                      [s[(su, st)].captured if (su, st) in s else None for su, _ in points],
                      fmt='o-', label=st, ms=4)
        ax.set_xticks(range(len(points)), [name for _, name in points])
        ax.set_xlabel(label)
    ax = axes[2]
    bins = list(zip(SPEED_BINS, SPEED_BINS[1:]))
    for st in shown:
        ts = [t for r in rows if r['suite'] == 'default' and r['strategy'] == st
              for t in r['targets']]
        w = []
        for a, b in bins:
            inside = [t for t in ts if a <= t['speed'] < b or (b == SPEED_BINS[-1] and
                                                                t['speed'] == b)]
            w.append(wilson(sum(t['captured'] is not None for t in inside), len(inside)))
        _errorbar(ax, [i + dodge[st] for i in range(len(bins))], w, fmt='o-', label=st, ms=4)
    ax.set_xticks(range(len(bins)), [f'{a:.2f}-{b:.2f}' for a, b in bins])
    ax.set_xlabel("target speed (m/s), suite 'default'")
    axes[0].set_ylabel('targets captured (fraction, 95% Wilson)')
    axes[0].set_ylim(0, 1.02)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _model(checks: list[dict], path: Path) -> Path:
    fig = Figure(figsize=(5.2, 5))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], '-', color='0.6', lw=1)
    for (suite, strategy), marker in zip(sorted({(c['suite'], c['strategy']) for c in checks}),
                                         'osD^v<>p*hX' * 4):
        mine = [c for c in checks if (c['suite'], c['strategy']) == (suite, strategy)]
        _errorbar(ax, [c['predicted'] for c in mine], [c['measured'] for c in mine],
                  fmt=marker, ms=5, label=f'{suite}, {strategy}')
    ax.set_xlabel('predicted P_S^k (k = 1, 2, 3)')
    ax.set_ylabel('measured: targets seen by >= k sensors (95% Wilson)')
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def write_readme(readme: Path, text: str, figures: Sequence[Path]) -> None:
    """Put ``text`` and the figures between the README's markers (making the section once)."""
    links = ' '.join(f'![{f.stem}]({os.path.relpath(f, readme.parent)})' for f in figures)
    block = f'{BEGIN}\n{text}\n\n{links}\n{END}'
    doc = readme.read_text() if readme.is_file() else ''
    if BEGIN in doc and END in doc:
        head, rest = doc.split(BEGIN, 1)
        doc = head + block + rest.split(END, 1)[1]
    else:
        section = (f'{SECTION}\n\nMade by `mission_benchmark --readme README.md` (see '
                   f'`mission_benchmark --help`).\n\n{block}\n\n')
        at = doc.find(AFTER)
        nxt = doc.find('\n## ', at + len(AFTER)) if at >= 0 else -1
        doc = doc[:nxt + 1] + section + doc[nxt + 1:] if nxt >= 0 else \
            doc.rstrip('\n') + '\n\n' + section
    readme.write_text(doc)
