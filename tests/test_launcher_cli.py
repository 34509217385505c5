"""The launcher's options that cannot work together, and what a run folder may hold.

Each mistake is one line on stderr and exit 2, before the run folder is made or replaced.
"""

from pathlib import Path
import subprocess

from conftest import BIN
import pytest

from mp_bringup.launcher import main, RUN_MARKER
from mp_msgs_py.scenario import scenario_path


@pytest.mark.parametrize('args, message', [
    (['--time-limit', 'nan'], '--time-limit must be a number of seconds > 0, got nan'),
    (['--time-limit', '-5'], '--time-limit must be a number of seconds > 0, got -5'),
    (['--time-limit', '0'], '--time-limit must be a number of seconds > 0, got 0'),
    (['--time-limit', 'inf', '--in-process'], 'got inf'),
    (['--in-process', '--sim-only'], '--sim-only runs the sim node alone'),
    (['--in-process', '--no-record'], '--no-record drops the bag'),
    (['--in-process', '--respawn', 'planner'], '--in-process has none'),
])
def test_options_that_cannot_work_are_one_line_and_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / 'out'
    assert main(['--output', str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err, err
    assert not out.exists()


@pytest.mark.parametrize('in_process', [True, False])
def test_a_scenario_inside_the_folder_a_run_replaces_is_kept(tmp_path, capsys, in_process):
    """Re-running into an earlier run's folder would delete the scenario kept there."""
    out = tmp_path / 'out'
    out.mkdir()
    (out / RUN_MARKER).write_text('written by marco_polo\n')
    mine = out / 'my.yaml'
    text = scenario_path('paper').read_text()
    mine.write_text(text)
    args = ['--scenario', str(mine), '--output', str(out)]
    assert main([*args, '--in-process'] if in_process else args) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'lies inside --output' in err, err
    assert mine.read_text() == text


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
    assert 0.0 <= t < 120.0  # stopped before the scenario's end
    assert 'run failed (exit 1)' in done.stdout and 'Traceback' not in done.stderr
    assert not (out / 'summary.json').exists()
    assert not Path(out / 'run.png').exists()
