"""The report written by a worker forked before the run (mp_bringup.report_ahead)."""

from dataclasses import replace
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from mp_bringup import report_ahead
from mp_bringup.report import write_report
from mp_bringup.report_ahead import ReportAhead
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import load_scenario


@pytest.fixture(scope='module')
def short_run():
    scenario = replace(load_scenario('paper'), duration=12.0)
    return scenario, run_in_process(scenario)


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def alive(pid: int) -> bool:
    return os.waitpid(pid, os.WNOHANG) == (0, 0)


@pytest.mark.parametrize('animation', [False, True])
def test_the_report_written_ahead_is_the_one_written_here(short_run, tmp_path, animation,
                                                          monkeypatch):
    scenario, run = short_run
    here, ahead = tmp_path / 'here', tmp_path / 'ahead'
    here.mkdir()
    ahead.mkdir()
    expected = write_report(scenario, run, here, animation)
    with ReportAhead() as reporter:
        assert reporter.ahead

        # The worker is a copy of this process from before: it keeps the real one.
        monkeypatch.setattr(report_ahead, '_write_report', not_here)
        got = reporter.write(scenario, run, ahead, animation)
        assert not reporter.ahead and reporter.pid is None  # one report per worker
    assert (got.text, got.summary, got.figure) == (expected.text, expected.summary,
                                                    ahead / 'run.png')
    assert files(ahead) == files(here)
    assert sorted(files(here)) == sorted(['run.png', 'summary.json', 'summary.txt'] +
                                         (['run.gif'] if animation else []))


def test_a_worker_that_died_leaves_the_report_to_this_process(short_run, tmp_path):
    scenario, run = short_run
    here, ahead = tmp_path / 'here', tmp_path / 'ahead'
    here.mkdir()
    ahead.mkdir()
    write_report(scenario, run, here, False)
    reporter = ReportAhead()
    os.kill(reporter.pid, signal.SIGKILL)
    got = reporter.write(scenario, run, ahead, False)
    assert got.figure == ahead / 'run.png' and files(ahead) == files(here)


def not_here(*args):
    raise AssertionError('written in this process, not by the worker')


def test_an_error_of_the_report_is_raised_here_as_it_would_be(short_run, tmp_path,
                                                               monkeypatch):
    scenario, run = short_run
    missing = tmp_path / 'no' / 'such' / 'folder'
    with pytest.raises(FileNotFoundError) as here:
        write_report(scenario, run, missing, False)
    with ReportAhead() as reporter:
        monkeypatch.setattr(report_ahead, '_write_report', not_here)  # the worker's, below
        with pytest.raises(FileNotFoundError) as ahead:
            reporter.write(scenario, run, missing, False)
    assert str(ahead.value) == str(here.value)
    assert any('in the report worker' in note for note in ahead.value.__notes__)


def refuse():
    raise RuntimeError('this does not unpickle')


class Unpicklable:
    """Pickles, and fails to unpickle.

    An exception whose __init__ takes other arguments than its args does so too, unless a
    library mends exceptions' pickling (tblib's, which distributed installs, in the suite).
    """

    def __reduce__(self):
        return refuse, ()


def test_an_answer_that_does_not_unpickle_leaves_the_report_to_this_process(short_run,
                                                                            tmp_path,
                                                                            monkeypatch):
    scenario, run = short_run
    monkeypatch.setattr(report_ahead, '_write_report', lambda *args: Unpicklable())
    reporter = ReportAhead()  # the worker's copy answers with it
    monkeypatch.undo()
    got = reporter.write(scenario, run, tmp_path, False)
    assert got.figure == tmp_path / 'run.png' and got.figure.exists()


def test_ctrl_c_while_the_worker_writes_ends_it_at_once(short_run, tmp_path, monkeypatch):
    scenario, run = short_run
    late = tmp_path / 'written_late'

    def slow(*args):  # a report that takes long (a long run's GIF)
        time.sleep(30.0)
        late.write_text('the worker wrote on after the launcher gave up')
    monkeypatch.setattr(report_ahead, '_write_report', slow)
    reporter = ReportAhead()  # the worker's copy is the slow one
    monkeypatch.undo()
    pid = reporter.pid
    fired = []

    def interrupt(signum, frame):
        fired.append(time.monotonic())
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 1.0)
        with pytest.raises(KeyboardInterrupt):
            reporter.write(scenario, run, tmp_path, True)
        ended = time.monotonic()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    assert fired and ended - fired[0] < 0.5  # not the worker's 30 s
    with pytest.raises(ChildProcessError):  # killed and reaped: it writes nothing more
        os.waitpid(pid, os.WNOHANG)
    assert not late.exists() and not reporter.ahead


def test_the_worker_ignores_ctrl_c_and_close_ends_it(short_run, tmp_path):
    scenario, run = short_run
    reporter = ReportAhead()
    pid = reporter.pid
    os.kill(pid, signal.SIGINT)  # as Ctrl-C reaches the whole process group
    time.sleep(0.3)
    assert alive(pid)
    reporter.close()  # a run given up on: no report, the worker ended and reaped
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)
    assert not reporter.ahead
    got = reporter.write(scenario, run, tmp_path, False)  # then written here
    assert got.figure.exists()


def test_the_summary_and_the_benchmark_need_no_matplotlib():
    code = ('import sys, mp_bringup.report, mp_bringup.mission_metrics\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] == "matplotlib"))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == '[]'


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='a worker only on Linux')
def test_the_worker_dies_with_its_launcher_killed_outright(tmp_path):
    # A launcher killed (SIGKILL: no handler, no close) while its worker writes: nothing of
    # it may write into the run's output afterwards.
    late = tmp_path / 'late.txt'
    code = ('import os, pathlib, signal, sys, threading, time\n'
            'from mp_bringup import report_ahead\n'
            'def slow(scenario, run, output, animation):\n'
            '    time.sleep(1.5)\n'
            '    pathlib.Path(output).write_text(str(os.getpid()))\n'
            'report_ahead._write_report = slow\n'
            'reporter = report_ahead.ReportAhead()\n'
            'print(reporter.pid, flush=True)\n'
            'threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGKILL)).start()\n'
            'reporter.write(None, None, sys.argv[1], False)\n')
    proc = subprocess.run([sys.executable, '-c', code, str(late)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    worker = int(proc.stdout.split()[0])
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        os.kill(worker, signal.SIGKILL)
        pytest.fail(f'the worker {worker} outlived its launcher')
    time.sleep(1.5)  # when it would have written
    assert not late.exists()
