"""A node whose launcher dies: SIGTERM at once; a stuck one says where it was, and ends.

A plain process stands for a node here (what :func:`mp_msgs_py.nodes.die_with_launcher`
does needs no ROS), and another for its launcher, killed with SIGKILL as nothing can
catch. The node is told it was started by the launcher (``MARCO_POLO_LAUNCHER_PID``).
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

import psutil
import pytest

from mp_msgs_py import nodes

NODE = textwrap.dedent("""
    import signal, sys, time
    from pathlib import Path
    from mp_msgs_py import nodes
    nodes.ORPHAN_GRACE = 1.0
    out = Path(sys.argv[1])
    if sys.argv[2] == 'stops':
        signal.signal(signal.SIGTERM, lambda *_: (out.write_text('SIGTERM'), sys.exit(0)))
    else:
        signal.signal(signal.SIGTERM, lambda *_: out.write_text('SIGTERM, ignored'))
    nodes.when_stuck(lambda: Path(sys.argv[1] + '.last_words').write_text(str(time.time())))
    assert nodes.die_with_launcher(poll=0.05)

    def stuck_in_its_work():
        while True:
            time.sleep(0.05)
    stuck_in_its_work()
""")
LAUNCHER = textwrap.dedent("""
    import os, subprocess, sys, time
    env = dict(os.environ, MARCO_POLO_LAUNCHER_PID=str(os.getpid()))
    child = subprocess.Popen([sys.executable, '-c', sys.argv[1], *sys.argv[2:]], env=env)
    print(child.pid, flush=True)
    time.sleep(120)
""")


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def orphan(tmp_path: Path, behaviour: str) -> tuple[int, float, Path]:
    """Start a node under a launcher, SIGKILL the launcher; return (pid, seconds to end, out)."""
    out = tmp_path / 'said.txt'
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / 'log'))
    launcher = subprocess.Popen([sys.executable, '-c', LAUNCHER, NODE, str(out), behaviour],
                                stdout=subprocess.PIPE, text=True, env=env)
    try:
        pid = int(launcher.stdout.readline())
        time.sleep(1.0)  # the node's watch is set up
        assert not gone(pid)
        launcher.kill()
        launcher.wait(timeout=10)
        start = time.monotonic()
        while not gone(pid) and time.monotonic() - start < 20.0:
            time.sleep(0.05)
        took = time.monotonic() - start
    finally:
        launcher.kill()
    if not gone(pid):
        os.kill(pid, signal.SIGKILL)
        pytest.fail(f'the orphan was still running {took:.1f} s after its launcher died')
    return pid, took, out


def test_an_orphan_gets_sigterm_at_once(tmp_path):
    _, took, out = orphan(tmp_path, 'stops')
    assert out.read_text() == 'SIGTERM'
    assert took < 2.0
    assert not Path(f'{out}.last_words').exists()  # it stopped: no last words
    assert not (tmp_path / 'log').exists() or not list((tmp_path / 'log').glob('*_stuck.txt'))


def test_an_orphan_stuck_after_sigterm_ends_and_says_where(tmp_path):
    pid, took, out = orphan(tmp_path, 'ignores')
    assert out.read_text() == 'SIGTERM, ignored'
    assert 1.0 <= took < 5.0  # the grace (1 s here), then the end
    stuck = list((tmp_path / 'log').glob(f'*_{pid}_stuck.txt'))
    assert len(stuck) == 1, list((tmp_path / 'log').iterdir())
    text = stuck[0].read_text()
    assert 'still running 1 s after SIGTERM' in text
    assert 'stuck_in_its_work' in text  # the main thread's stack: where it was
    # Its last words were said (a recorder's: the repair of its bag), after the dump.
    said = float(Path(f'{out}.last_words').read_text())
    assert said >= stuck[0].stat().st_mtime - 0.05


def test_a_node_run_by_hand_is_not_watched(monkeypatch):
    monkeypatch.delenv(nodes.LAUNCHER_PID, raising=False)
    assert not nodes.die_with_launcher()
    monkeypatch.setenv(nodes.LAUNCHER_PID, 'not a pid')
    assert not nodes.die_with_launcher()
