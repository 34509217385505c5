"""The mission benchmark end to end on a tiny suite, its intervals and its README section."""

from concurrent.futures import ProcessPoolExecutor
import json
import math

import numpy as np
import pytest
from scipy import stats

from mp_bringup import benchmark_report as report
from mp_bringup.benchmark import make_jobs, read_rows, sweep
from mp_bringup.intervals import bootstrap_ratio, mean_t, wilson
from mp_bringup.suites import Family, Suite

TINY = Suite('default', Family('tiny', rate=0.2, max_count=2, t_end=8.0, duration=20.0), 2,
             'a tiny suite for the tests')
"""Two 20 s scenarios on the paper's map (named ``default`` so the tables pick it)."""
STRATEGIES = ['paper', 'entry-bound']


def _same(rows_a, rows_b) -> None:
    strip = [{k: v for k, v in r.items() if k != 'wall'} for r in rows_a]
    assert strip == [{k: v for k, v in r.items() if k != 'wall'} for r in rows_b]


class StopSweepError(Exception):
    """The sweep interrupted after its first row."""


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    jobs = make_jobs([TINY], STRATEGIES)
    path = tmp_path_factory.mktemp('bench') / 'results.jsonl'
    with ProcessPoolExecutor(2) as pool:
        rows = sweep(jobs, path, pool, progress=False)
    return jobs, rows


def test_a_sweep_gives_one_row_per_scenario_and_strategy(reference):
    jobs, rows = reference
    assert [(r['suite'], r['seed'], r['strategy']) for r in rows] == [j.key for j in jobs]
    assert len(rows) == 4
    for r in rows:
        assert r['targets'], 'the tiny suite has targets in every scenario'
        for t in r['targets']:
            assert t['entered'] <= 8.0 and (t['captured'] is None or t['captured'] <= 20.0)


def test_an_interrupted_sweep_resumes_with_the_same_rows(reference, tmp_path):
    jobs, rows = reference
    path = tmp_path / 'results.jsonl'

    def stop(row):
        raise StopSweepError

    with ProcessPoolExecutor(1) as pool:
        with pytest.raises(StopSweepError):
            sweep(jobs, path, pool, progress=False, on_row=stop)
        kept = path.read_text().splitlines()
        assert 1 <= len(kept) < len(jobs)
        resumed = sweep(jobs, path, pool, progress=False)
        _same(rows, resumed)
        assert len(path.read_text().splitlines()) == len(jobs)  # nothing done twice
        # A row whose job changed is run again (and only that one).
        first = json.loads(kept[0])
        stale = {**first, 'spec': 'changed'}
        path.write_text(path.read_text() + json.dumps(stale) + '\n')
        again = sweep(jobs, path, pool, progress=False)
    _same(rows, again)
    assert len(path.read_text().splitlines()) == len(jobs) + 2
    assert len(read_rows(path)) == len(jobs)


def test_a_dask_cluster_gives_the_same_rows(reference, tmp_path):
    distributed = pytest.importorskip('distributed')
    jobs, rows = reference
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        got = sweep(jobs, tmp_path / 'results.jsonl', client.get_executor(), progress=False)
    _same(rows, got)


def test_the_tables_figures_and_readme_section(reference, tmp_path):
    _, rows = reference
    text = report.tables(rows, {'commit': 'abc1234', 'cores': 2, 'python': '3.11',
                                'platform': 'Linux', 'processor': 'x86_64', 'elapsed': 1.0,
                                'jobs': 4, 'workers': 2})
    assert '`paper`' in text and '`entry-bound`' in text and 'abc1234' in text
    figures = report.figures(rows, tmp_path / 'fig')
    assert all(f.stat().st_size > 1000 for f in figures)
    readme = tmp_path / 'README.md'
    readme.write_text("# X\n\n## The main job: the paper's run\n\ntext\n\n## Layout\n\nmore\n")
    report.write_readme(readme, text, figures)
    once = readme.read_text()
    assert once.index('## The main job') < once.index('## Mission benchmark') < \
        once.index('## Layout')
    report.write_readme(readme, text, figures)
    assert readme.read_text() == once  # regenerated in place, not appended
    report.write_readme(readme, 'new table', figures)
    assert 'new table' in readme.read_text() and text not in readme.read_text()


def test_the_model_check_compares_with_the_predicted_coverage():
    rows = [{'suite': 'default', 'strategy': 'static', 'seed': i, 'predicted': {
        '1': 0.5, '2': 0.2, '3': 0.0}, 'targets': [
        {'left': 10.0, 'sensors_all': s, 'events_all': s} for s in ([1, 2] if i % 2 else
                                                                    [0, 0])]}
        for i in range(50)]
    by_k = {c['k']: c for c in report.model_check(rows)}
    assert by_k[1]['measured'][0] == pytest.approx(0.5) and by_k[1]['z'] == pytest.approx(0.0)
    assert by_k[2]['measured'][0] == pytest.approx(0.25)
    assert by_k[2]['z'] == pytest.approx((0.25 - 0.2) / math.sqrt(0.2 * 0.8 / 100))


@pytest.mark.parametrize('n,p', [(10, 0.1), (40, 0.2), (100, 0.5), (200, 0.03)])
def test_wilson_covers_the_true_fraction_95_percent_of_the_time(n, p):
    # Exact coverage over the binomial distribution (not a simulation).
    cover = sum(stats.binom.pmf(k, n, p) for k in range(n + 1)
                if wilson(k, n)[1] <= p <= wilson(k, n)[2])
    assert 0.92 < cover < 0.99


def test_wilson_known_values_and_symmetry():
    assert wilson(0, 10)[2] == pytest.approx(0.2775, abs=1e-4)  # the textbook 0/10 bound
    for k in range(11):
        p, lo, hi = wilson(k, 10)
        q, lo2, hi2 = wilson(10 - k, 10)
        assert lo == pytest.approx(1 - hi2) and lo <= p <= hi


def test_t_interval_and_bootstrap_cover_their_targets():
    rng = np.random.default_rng(1)
    hits = sum(lo <= 3.0 <= hi for lo, hi in
               (mean_t(rng.normal(3.0, 2.0, 6))[1:] for _ in range(4000)))
    assert abs(hits / 4000 - 0.95) < 0.015
    den = rng.integers(1, 6, 50)
    assert bootstrap_ratio(2 * den, den) == pytest.approx((2.0, 2.0, 2.0))
    num = rng.binomial(den, 0.4)
    ratio, lo, hi = bootstrap_ratio(num, den)
    assert ratio == pytest.approx(num.sum() / den.sum()) and lo < ratio < hi


def test_a_capture_counts_as_pursued_only_after_a_pursuit_of_that_target():
    def target(tid, by, at):
        return {'id': tid, 'captured': at, 'captured_by': by, 'entered': 0.0, 'events': 1,
                'confirmed': None}
    row = {'suite': 'default', 'strategy': 'paper', 'seed': 0, 'distance': 1.0,
           'collisions': 0, 'false_pursuits': 0, 'wall': 1.0,
           'targets': [target(0, 1, 20.0), target(1, 2, 30.0), target(2, 3, 5.0),
                       target(3, None, None)],
           'pursuits': [{'t': 10.0, 'pursuer': 1, 'track': 4, 'target': 0},  # chased
                        {'t': 12.0, 'pursuer': 4, 'track': 5, 'target': 1},  # someone else
                        {'t': 9.0, 'pursuer': 3, 'track': 6, 'target': 2}]}  # after it
    x = report.summarize([row])[('default', 'paper')]
    assert (x.chased, round(x.captured[0] * x.targets)) == (1, 3)


@pytest.mark.parametrize('args, content, message', [
    (['--workers', '0'], None, '--workers must be at least 1'),
    (['--results', '{tmp}/afile/r.jsonl'], None, 'afile is a file, not a folder'),
    (['--results', '{tmp}'], None, 'is a folder, not a file'),
    (['--report-only', '--results', '{tmp}/none.jsonl'], None,
     'none.jsonl: no such file (--report-only reads its rows)'),
    (['--report-only', '--results', '{tmp}/r.jsonl'], b'\xff\xfe\n',
     'r.jsonl: not a results file (not UTF-8 text, byte 0)'),
    (['--report-only', '--results', '{tmp}/r.jsonl'], b'{"a": 1}\n',
     "r.jsonl:1: not a row of mission_benchmark (a JSON object with 'suite', 'seed' and "
     "'strategy')"),
    (['--report-only', '--results', '{tmp}/r.jsonl'], b'name: paper\nstrategy: catch\n',
     'r.jsonl:1: not a results file (a line that is not JSON)'),
    (['--report-only', '--results', '{tmp}/r.jsonl'], b'hello: world\n',
     'r.jsonl:1: not a results file (a line that is not JSON)'),
], ids=['workers', 'under-a-file', 'a-folder', 'missing', 'not-utf8', 'not-a-row', 'yaml',
        'one-line'])
def test_a_results_file_or_option_that_cannot_work_is_a_clear_error(tmp_path, capsys, args,
                                                                    content, message):
    """Refused before any scenario is placed or run: exit 2, the last stderr line says why."""
    from mp_bringup.benchmark import main
    (tmp_path / 'afile').write_text('')
    if content is not None:
        (tmp_path / 'r.jsonl').write_bytes(content)
    with pytest.raises(SystemExit) as stop:
        code = main(['--quick', '--suites', 'default',
                     *(a.format(tmp=tmp_path) for a in args)])
        raise SystemExit(code)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].endswith(message) and 'Traceback' not in err, err
    assert not (tmp_path / 'placements.json').exists()


def test_a_readme_with_no_rows_to_write_is_refused(tmp_path, capsys):
    from mp_bringup.benchmark import main
    results, readme = tmp_path / 'r.jsonl', tmp_path / 'README.md'
    results.write_text('')
    readme.write_text('untouched\n')
    assert main(['--quick', '--report-only', '--results', str(results), '--readme',
                 str(readme), '--figures', str(tmp_path / 'fig')]) == 1
    assert capsys.readouterr().err.splitlines()[-1] == (
        f'mission_benchmark: error: no rows of these jobs in {results}: nothing to write into '
        f'{readme}')
    assert readme.read_text() == 'untouched\n' and not (tmp_path / 'fig').exists()
