"""The launcher's ``--nodes``: one host's part of a run, and a sim followed on another host.

A part gets the whole run's specs (the same parameters as on one host); a bad name is one
line and exit 2 before anything is created; a launcher without the sim ends when the sim,
followed on ``/clock``, has simulated the end and left the graph, and not before.
"""

import io
import os
from pathlib import Path
import stat
import sys
import threading
import time
from typing import Optional

import pytest

from mp_bringup import launcher
from mp_bringup.launcher import main, node_specs, NodeSpec, run, select_nodes
from mp_msgs_py.scenario import load_scenario


def paper_specs() -> list[NodeSpec]:
    sc = load_scenario('paper')
    return node_specs(sc, sc.source, Path('bag'), lockstep=True, status_file=Path('s.json'))


def test_a_part_is_the_whole_runs_specs_in_start_order():
    specs = paper_specs()
    part = select_nodes(specs, ['sim', 'tracker', 'recorder'])
    assert [s.name for s in part] == ['recorder', 'tracker', 'sim']
    whole = {s.name: s for s in specs}
    for s in part:
        assert s == whole[s.name]
    # The sim of a part still waits for every controller, wherever they run.
    assert part[-1].params['expected_controllers'] == 5
    assert part[-1].params['wait_for_stages'] is True


def test_pursuit_names_every_pursuit_and_a_pursuit_only_itself():
    specs = paper_specs()
    assert [s.name for s in select_nodes(specs, ['pursuit', 'planner'])] == [
        'planner', *(f'pursuit_{i}' for i in range(5))]
    assert [s.name for s in select_nodes(specs, ['pursuit_3'])] == ['pursuit_3']
    parts = [select_nodes(specs, names) for names in (
        ['recorder', 'sim'], ['tracker', 'planner'], ['pursuit_0', 'pursuit_1'],
        ['pursuit_2', 'pursuit_3', 'pursuit_4'])]
    assert sorted(s.name for p in parts for s in p) == sorted(s.name for s in specs)


@pytest.mark.parametrize('lockstep', [True, False])
def test_the_stages_read_sim_time_only_when_they_run_free(lockstep):
    # In lockstep they step on the sim's notices, at their stamps: off /clock there. The
    # recorder stamps the bag in sim time either way; the sim is the clock.
    sc = load_scenario('paper')
    specs = {s.name: s for s in node_specs(sc, sc.source, Path('bag'), lockstep=lockstep)}
    stages = ['tracker', 'planner', *(f'pursuit_{i}' for i in range(5))]
    assert {name: specs[name].params['use_sim_time'] for name in stages} == dict.fromkeys(
        stages, not lockstep)
    assert specs['recorder'].params['use_sim_time'] is True
    assert 'use_sim_time' not in specs['sim'].params


@pytest.mark.parametrize('lockstep', [True, False])
def test_in_lockstep_every_process_but_the_sim_runs_as_a_batch_process(lockstep, tmp_path):
    sc = load_scenario('paper')
    specs = node_specs(sc, sc.source, Path('bag'), lockstep=lockstep)
    assert {s.name: s.batch for s in specs} == {s.name: lockstep and s.name != 'sim'
                                                 for s in specs}
    if not sys.platform.startswith('linux'):
        return
    # The process and a thread it makes later are batch (a spec's command stands in).
    probe = ('import os, threading\n'
             'seen = []\n'
             't = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))\n'
             't.start(); t.join()\n'
             'print("policy", os.sched_getscheduler(0) == os.SCHED_BATCH,'
             ' seen[0] == os.SCHED_BATCH)')
    spec = next(s for s in specs if s.name == 'planner')
    out = io.StringIO()
    process = launcher.Process(spec, dict(os.environ), tmp_path, out,
                               command=[sys.executable, '-c', probe])
    try:
        assert process.popen.wait(timeout=30) == 0
    finally:
        process.popen.kill()
        process.close()
    # (A launcher that is itself a batch process passes that on to every child.)
    expected = lockstep or os.sched_getscheduler(0) == os.SCHED_BATCH
    line = next(ln for ln in out.getvalue().splitlines() if 'policy' in ln.split())
    assert line.split()[-2:] == [str(expected)] * 2, line


@pytest.mark.parametrize('names, word', [(['pursuit_5'], "'pursuit_5'"), (['sims'], "'sims'"),
                                         ([], 'names no node')])
def test_a_name_that_is_no_node_of_the_run_is_refused(names, word):
    with pytest.raises(ValueError, match=word):
        select_nodes(paper_specs(), names)


def test_a_sim_only_run_has_no_pursuits_to_name():
    sc = load_scenario('paper')
    specs = node_specs(sc, sc.source, None, lockstep=True, sim_only=True)
    with pytest.raises(ValueError, match=r"no node 'pursuit'.*\(nodes: sim\)"):
        select_nodes(specs, ['pursuit'])


@pytest.mark.parametrize('args, word', [
    (['--nodes', 'sim,plannr'], "no node 'plannr'"),
    (['--nodes', ','], 'names no node'),
    (['--nodes', 'sim', '--in-process'], '--in-process'),
    (['--nodes', 'recorder', '--no-record'], "no node 'recorder'")])
def test_bad_nodes_is_one_line_and_exit_2_with_nothing_created(tmp_path, capsys, args, word):
    out = tmp_path / 'out'
    assert main(['--output', str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and word in err and 'Traceback' not in err
    assert not out.exists()


@pytest.fixture
def idle_node(tmp_path) -> NodeSpec:
    """Return a stand-in node: a process that runs until stopped, whatever its arguments."""
    script = tmp_path / 'idle'
    script.write_text(f'#!{sys.executable}\nimport time\nwhile True:\n    time.sleep(0.1)\n')
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return NodeSpec('pursuit_0', str(script), namespace='pursuer_0')


class FakeSim(threading.Thread):
    """A ``/clock`` publisher in the test's own context: the sim, seen from another host.

    Once the launcher listens, it publishes sim time up to ``first``, then (if ``last``) up
    to the end, noting each time whether the launcher was still running; then it leaves.
    """

    def __init__(self, ros_context, first: float, last: Optional[float], ended: threading.Event):
        super().__init__(daemon=True)
        self.context, self.first, self.last, self.ended = ros_context, first, last, ended
        self.running_after: list[bool] = []
        self.error: Optional[str] = None

    def run(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from mp_msgs_py import conversions as cv, names, qos
        node = rclpy.create_node('sim', context=self.context)
        pub = node.create_publisher(Clock, names.CLOCK, qos.CLOCK)
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        t = 0.0

        def publish_until(t_end: float) -> None:
            nonlocal t
            while t <= t_end + 1e-9:
                pub.publish(Clock(clock=cv.time_to_msg(t)))
                executor.spin_once(timeout_sec=0.02)
                t += 0.5
        try:
            deadline = time.monotonic() + 20.0
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if pub.get_subscription_count() == 0:
                self.error = 'the launcher never subscribed to /clock'
                return
            for t_end in (self.first, self.last):
                if t_end is None:
                    break
                publish_until(t_end)
                time.sleep(1.0)
                self.running_after.append(not self.ended.is_set())
            node.destroy_publisher(pub)
            executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()


def run_beside(sim_args: tuple, spec: NodeSpec, tmp_path: Path, ros_context,
               **kwargs) -> tuple[int, FakeSim, str]:
    """Run ``spec`` without the sim (in this thread: run sets signal handlers) beside a FakeSim."""
    ended = threading.Event()
    sim = FakeSim(ros_context, *sim_args, ended)
    sim.start()
    log = tmp_path / 'launcher.txt'
    try:
        with open(log, 'w') as out:
            status = run([spec], tmp_path / 'run', out=out, **kwargs)
    finally:
        ended.set()
        sim.join(timeout=30.0)
    assert sim.error is None, sim.error
    return status, sim, log.read_text()


@pytest.mark.ros
def test_without_the_sim_the_run_ends_when_the_sim_has_simulated_the_end(
        tmp_path, ros_context, idle_node):
    status, sim, text = run_beside((4.0, 5.0), idle_node, tmp_path, ros_context, end=5.0,
                                   time_limit=40.0)
    assert status == 0, text
    # Not ended at t = 4 s, nor at t = 5 s while the sim was still in the graph.
    assert sim.running_after == [True, True], text
    assert 'simulated the end (t = 5.00 s)' in text
    assert 'pursuit_0' in text


@pytest.mark.ros
def test_a_sim_that_leaves_before_the_end_is_waited_for_not_taken_as_the_end(
        tmp_path, ros_context, idle_node):
    status, sim, text = run_beside((3.0, None), idle_node, tmp_path, ros_context, end=5.0,
                                   time_limit=8.0)
    assert status == 1, text  # the time limit, not a completed run
    assert 'left the graph at t = 3.00 s before the end (5 s)' in text
    assert 'longer than 8 s' in text


def test_the_end_is_taken_after_the_grace_if_the_sim_stays(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(launcher.time, 'monotonic', lambda: now[0])
    lines = []

    class Out:
        def write(self, text: str) -> None:
            lines.append(text)
    remote = launcher._RemoteSim(10.0, Out())
    assert not remote.finished(None, True)
    assert not remote.finished(9.95, True)
    assert not remote.finished(10.0, True)
    now[0] += launcher.END_GRACE - 0.1
    assert not remote.finished(10.0, True)
    now[0] += 0.2
    assert remote.finished(10.0, True)
    assert 'simulated the end (t = 10.00 s)' in lines[-1]



def test_stop_all_signals_every_process_before_it_waits_and_escalates(tmp_path):
    # Three stand-in nodes that take 0.5 s to shut down on SIGINT, one of which ignores
    # SIGINT (SIGTERM ends it): every SIGINT arrives before the first process has ended.
    node = ('import pathlib, signal, sys, time\n'
            'out = pathlib.Path(sys.argv[1])\n'
            'def on(sig, _):\n'
            '    name = signal.Signals(sig).name\n'
            '    out.write_text(out.read_text() + f"{name} {time.time()}\\n")\n'
            '    if sig == signal.SIGINT and sys.argv[2] == "ignore":\n'
            '        return\n'
            '    time.sleep(0.5)\n'
            '    out.write_text(out.read_text() + f"exit {time.time()}\\n")\n'
            '    sys.exit(0)\n'
            'signal.signal(signal.SIGINT, on)\n'
            'signal.signal(signal.SIGTERM, on)\n'
            'out.write_text("")\n'
            'print("ready", flush=True)\n'
            'while True:\n'
            '    time.sleep(0.01)\n')
    spec = paper_specs()[0]
    out = io.StringIO()
    files = [tmp_path / f'node_{k}.txt' for k in range(3)]
    procs = [launcher.Process(spec, dict(os.environ), tmp_path, out, command=[
        sys.executable, '-c', node, str(f), 'ignore' if k == 2 else 'obey'])
        for k, f in enumerate(files)]
    try:
        deadline = time.monotonic() + 30.0
        while out.getvalue().count('ready') < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert out.getvalue().count('ready') == 3
        launcher.stop_all(procs, deadline=5.0)  # (long: a loaded machine's SIGINT handler)
        assert [p.popen.returncode for p in procs] == [0, 0, 0]
    finally:
        for p in procs:
            p.popen.kill()
            p.close()
    logs = [dict(line.split() for line in f.read_text().splitlines()) for f in files]
    assert [sorted(log) for log in logs] == [['SIGINT', 'exit']] * 2 + [
        ['SIGINT', 'SIGTERM', 'exit']]
    assert max(float(log['SIGINT']) for log in logs) < min(float(log['exit']) for log in logs)


@pytest.mark.ros
@pytest.mark.parametrize('value', [
    'run #1/paper.yaml', 'a: b/c.yaml', '[x]/c.yaml', '{x}', "it's.yaml", '2024', 'on',
    'true', 'null', '~', '', '- a', '"q"', 'ünï/ç.yaml', "'", "a ''b''", 'a\nb', '\r',
    'a\tb', 'a\x85b', 'a\x01b', 'a\x7fb', 'a\u2028b', '\\', 'a\\nb', '😀', ' lead ', '#',
])
def test_a_string_parameter_reaches_the_node_as_the_same_string(value, ros_domain):
    """The launcher's ``-p name:=value`` text, which rcl reads as YAML, reads back as itself.

    Read by rcl's own argument parser, as a started node would (a private context).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    spec = NodeSpec('sim', sys.executable + '/x', params={'scenario': value, 'seed': 3,
                                                          'lockstep': True, 'rate': 2.5})
    cmd = launcher.command_line(spec)
    ctx = Context()
    rclpy.init(args=cmd, context=ctx, domain_id=ros_domain)
    try:
        node = Node('sim', context=ctx, automatically_declare_parameters_from_overrides=True)
        got = {name: node.get_parameter(name).value
               for name in ('scenario', 'seed', 'lockstep', 'rate')}
        node.destroy_node()
    finally:
        ctx.try_shutdown()
    assert got == {'scenario': value, 'seed': 3, 'lockstep': True, 'rate': 2.5}


def test_a_node_that_crashes_as_it_is_stopped_is_said(tmp_path):
    """The run is complete (its sim finished), but a node's crash in its teardown is said."""
    body = {
        'sim': 'time.sleep(2.0)\nsys.exit(0)\n',  # runs its scenario, then ends
        'pursuit_0': 'signal.signal(signal.SIGINT, lambda *_: sys.exit(0))\n'
                     'while True:\n    time.sleep(0.05)\n',
        'pursuit_1': 'def crash(*_):\n    signal.signal(signal.SIGSEGV, signal.SIG_DFL)\n'
                     '    os.kill(os.getpid(), signal.SIGSEGV)\n'
                     'signal.signal(signal.SIGINT, crash)\n'
                     'while True:\n    time.sleep(0.05)\n'}
    specs = []
    for name in ('pursuit_0', 'pursuit_1', 'sim'):
        script = tmp_path / name
        script.write_text(f'#!{sys.executable}\nimport os, signal, sys, time\n{body[name]}')
        script.chmod(script.stat().st_mode | stat.S_IXUSR)
        specs.append(NodeSpec(name, str(script), namespace='' if name == 'sim' else
                              f'pursuer_{name[-1]}'))
    out = io.StringIO()
    assert run(specs, tmp_path / 'run', out=out, time_limit=60.0) == 0
    said = [line for line in out.getvalue().splitlines() if 'as it was stopped' in line]
    assert said == ["marco_polo: node 'pursuit_1' ended with signal 11 as it was stopped"]
