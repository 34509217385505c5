"""The launcher's options that cannot work together, and what a run folder may hold.

Each mistake is one line on stderr and exit 2, before the run folder is made or replaced.
"""

from pathlib import Path
import subprocess

from conftest import BIN
import pytest

from mp_bringup.launcher import main, RUN_MARKER
from mp_msgs_py.scenario import scenario_path


def exit_code(args: list[str]) -> int:
    """Return main's exit code, also when argparse exits (a value of the wrong kind)."""
    try:
        return main(args)
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize('args, message', [
    (['--time-limit', 'nan'], "argument --time-limit: 'nan' is not a finite number"),
    (['--time-limit', 'inf', '--in-process'], "'inf' is not a finite number"),
    (['--real-time-factor', 'nan'], "argument --real-time-factor: 'nan' is not a finite"),
    (['--respawn-delay', 'inf'], "argument --respawn-delay: 'inf' is not a finite number"),
    (['--time-limit', '-5'], '--time-limit must be a number of seconds > 0, got -5'),
    (['--time-limit', '0'], '--time-limit must be a number of seconds > 0, got 0'),
    (['--output', '{tmp}/afile/run'], 'cannot make the run folder: Not a directory'),
    (['--in-process', '--sim-only'], '--sim-only runs the sim node alone'),
    (['--in-process', '--no-record'], '--no-record drops the bag'),
    (['--in-process', '--respawn', 'planner'], '--in-process has none'),
    (['--in-process', '--no-lockstep'], '--no-lockstep lets the nodes run free'),
    (['--in-process', '--real-time-factor', '1'], '--real-time-factor paces the sim node'),
    (['--in-process', '-p', 'sim.marker_rate=2.0'],
     '-p sim.marker_rate is a parameter of the node, not of its stage'),
    (['--in-process', '-p', 'tracker.arrival_settle=0.01'],
     '-p tracker.arrival_settle is a parameter of the node'),
])
def test_options_that_cannot_work_are_one_line_and_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / 'out'
    (tmp_path / 'afile').write_text('')
    assert exit_code(['--output', str(out), *(a.format(tmp=tmp_path) for a in args)]) == 2
    err = capsys.readouterr().err
    # argparse's own errors come after its usage lines: the last line says why.
    assert err.splitlines()[-1].startswith('marco_polo: error: ') and message in \
        err.splitlines()[-1], err
    assert 'Traceback' not in err and not out.exists()


@pytest.mark.parametrize('in_process', [True, False])
@pytest.mark.parametrize('how', ['file', 'link', 'relative'])
def test_a_scenario_inside_the_folder_a_run_replaces_is_kept(tmp_path, capsys, monkeypatch,
                                                             in_process, how):
    """Re-running into an earlier run's folder would delete the scenario kept there.

    A link inside it to a file outside counts too: the nodes are given the link.
    """
    monkeypatch.chdir(tmp_path)
    out = tmp_path / 'out'
    out.mkdir()
    (out / RUN_MARKER).write_text('written by marco_polo\n')
    text = scenario_path('paper').read_text()
    mine = out / 'my.yaml'
    if how == 'link':
        (tmp_path / 'kept.yaml').write_text(text)
        mine.symlink_to(tmp_path / 'kept.yaml')
    else:
        mine.write_text(text)
    given = 'out/my.yaml' if how == 'relative' else str(mine)
    args = ['--scenario', given, '--output', 'out' if how == 'relative' else str(out)]
    assert main([*args, '--in-process'] if in_process else args) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'lies inside --output' in err, err
    assert mine.read_text() == text


def test_a_scenario_in_a_folder_that_is_no_run_folder_is_not_called_replaced(tmp_path,
                                                                              capsys):
    """The folder is refused as it is (not a run's), not for the scenario in it."""
    out = tmp_path / 'plain'
    out.mkdir()
    (out / 'my.yaml').write_text(scenario_path('paper').read_text())
    assert main(['--scenario', str(out / 'my.yaml'), '--output', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'is not a marco_polo run folder' in err and 'lies inside' not in err, err


def test_an_in_process_run_past_its_time_limit_stops_as_failed(tmp_path):
    """The default run takes about 1.5 s in process: a limit of 0.2 s stops it within."""
    out = tmp_path / 'out'
    done = subprocess.run([str(BIN / 'marco_polo'), '--in-process', '--no-animation',
                           '--time-limit', '0.2', '--output', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stdout + done.stderr
    stopped = [line for line in done.stdout.splitlines() if 'took longer than 0.2 s' in line]
    assert stopped, done.stdout
    t = float(stopped[0].split('stopped at ')[1].split(' s')[0])
    # Stopped well before the end: 0.2 s at some 100x real time is some 20 s simulated
    # (90 s would be 450x).
    assert 0.0 <= t < 90.0
    assert 'run failed (exit 1)' in done.stdout and 'Traceback' not in done.stderr
    assert not (out / 'summary.json').exists()
    assert not Path(out / 'run.png').exists()


def test_a_report_that_cannot_be_written_is_one_line_and_exit_1(tmp_path, capsys,
                                                                 monkeypatch):
    """A full disk, as a tmpfs of 60 KiB gave: the error names the folder and the reason."""
    import errno

    from mp_bringup import report_ahead

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, 'No space left on device', str(tmp_path / 'out' / 'x'))

    monkeypatch.setattr(report_ahead, '_write_report', full)
    sc = tmp_path / 'short.yaml'
    sc.write_text(scenario_path('paper').read_text().replace('duration: 120.0', 'duration: 2.0'))
    assert 'duration: 2.0' in sc.read_text()
    assert main(['--in-process', '--no-animation', '--scenario', str(sc), '--output',
                 str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [f'marco_polo: error: the report cannot be written to '
                                f'{tmp_path}/out: No space left on device ({tmp_path}/out/x)']


@pytest.mark.parametrize('status, code, outcome', [(0, 1, 'run failed (exit 1)'),
                                                   (3, 3, 'run degraded (exit 3)')])
def test_a_report_from_the_bag_that_cannot_be_written_keeps_the_runs_outcome(
        tmp_path, capsys, monkeypatch, status, code, outcome):
    """The nodes' run went as its status says; only the report failed (a full disk)."""
    import errno

    from mp_bringup import launcher, report_ahead

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, 'No space left on device')

    monkeypatch.setattr(report_ahead, '_write_report', full)
    monkeypatch.setattr(launcher, 'run', lambda *args, **kwargs: status)  # no nodes started
    out = tmp_path / 'out'
    assert main(['--no-animation', '--output', str(out)]) == code
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        f'marco_polo: error: the report cannot be written to {out}: No space left on device']
    assert captured.out.splitlines()[-1] == f'marco_polo: {outcome}'
