"""A run's report written by a process forked before the run, on the second core.

The report's figure needs matplotlib, whose import and first text (0.3-0.5 s) are a sixth
of a whole in-process default run. :class:`ReportAhead` forks a worker before the run that
does them (:func:`mp_bringup.report.prepare_plotting`) while the run goes on in this
process (or in the node processes the launcher started), then hands it the run, or the
path of the run's bag (a pickle over a pipe), to write: the same
:func:`mp_bringup.report.write_report`, the same files. The worker ends with ``os._exit``
once its answer is sent, so that no one waits for an interpreter's teardown, and is killed
if the launcher stops waiting for it (Ctrl-C), gives the run up or dies (a parent-death
signal). Where no worker can be
had (not Linux: fork without exec is unsafe on macOS; a worker that died, could not import
or whose answer does not come back) the report is written in this process, as it was; an
error of the report itself (an output folder that cannot be written) is raised here as it
would have been, with the worker's traceback as a note.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
import pickle
import signal
import sys
import traceback
from typing import BinaryIO, Optional, TYPE_CHECKING

_PR_SET_PDEATHSIG = 1
"""prctl(2): the signal a process gets when its parent dies (Linux)."""

if TYPE_CHECKING:
    from mp_bringup.report import Report
    from mp_bringup.run_data import RunData
    from mp_msgs_py.scenario import Scenario


def _write_report(scenario: Scenario, run: RunData | Path, output: Path,
                  animation: bool) -> Report:
    from mp_bringup.report import write_report
    return write_report(scenario, run, output, animation)


def _answer(jobs: BinaryIO, bag: bool = False) -> Optional[tuple]:
    """Import the plotting (and the bag reader), write the one report sent on ``jobs``.

    Returns None when none was sent.
    """
    try:
        from mp_bringup.report import prepare_plotting
        prepare_plotting()
        if bag:
            import mp_bringup.bag  # noqa: F401  (rosbags: some 0.1 s)
    except BaseException as exc:  # the launcher's own import of it will say why
        return ('unavailable', repr(exc))
    try:
        job = pickle.load(jobs)
    except EOFError:  # given up on (an interrupted or failed run)
        return None
    try:
        return ('report', _write_report(*job))
    except Exception as exc:  # raised in the launcher as it would have been there
        exc.add_note('in the report worker:\n' + ''.join(traceback.format_exc()))
        return ('error', exc)


def _die_with(parent: int) -> None:
    """End this worker (SIGKILL) when ``parent``, the launcher, dies, even by SIGKILL.

    Nothing may write into a run's output once its launcher has gone.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # (only Linux forks a worker)
    if os.getppid() != parent:  # it died before the death signal was set
        os._exit(1)


def _serve(jobs: BinaryIO, answers: BinaryIO, bag: bool = False) -> None:
    """Be the worker: answer the job (a report, an error, or why it cannot)."""
    answer = _answer(jobs, bag)
    if answer is None:
        return
    try:
        data = pickle.dumps(answer)
        pickle.loads(data)  # an exception that pickles may still not unpickle (its __init__)
    except Exception as exc:
        data = pickle.dumps(('unavailable', f'the answer does not pickle: {exc!r}'))
    answers.write(data)
    answers.flush()


class ReportAhead:
    """Write a run's report in a worker process that imported the plotting while the run went.

    Make it before the run and call :meth:`write` once the run is done, or :meth:`close` to
    give up; as a context manager it closes itself. ``bag``: the run will be a bag to read
    (the launcher's run of node processes), whose reader the worker imports too.
    """

    def __init__(self, bag: bool = False) -> None:
        self._pid: Optional[int] = None
        self._answered = False
        self._jobs: Optional[BinaryIO] = None
        self._answers: Optional[BinaryIO] = None
        if not sys.platform.startswith('linux'):
            return
        job_r, job_w = os.pipe()
        ans_r, ans_w = os.pipe()
        # What is buffered now would be written twice, by both processes.
        sys.stdout.flush()
        sys.stderr.flush()
        parent = os.getpid()
        try:
            pid = os.fork()
        except OSError:
            for fd in (job_r, job_w, ans_r, ans_w):
                os.close(fd)
            return
        if pid == 0:  # the worker: it must never return into the launcher's code
            code = 1
            try:
                # Ctrl-C reaches the whole process group: the launcher handles it.
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                _die_with(parent)
                os.close(job_w)
                os.close(ans_r)
                with os.fdopen(job_r, 'rb') as jobs, os.fdopen(ans_w, 'wb') as answers:
                    _serve(jobs, answers, bag)
                code = 0
            finally:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                finally:
                    os._exit(code)  # no teardown of the launcher's copy: nothing of it is ours
        os.close(job_r)
        os.close(ans_w)
        self._pid = pid
        self._jobs = os.fdopen(job_w, 'wb')
        self._answers = os.fdopen(ans_r, 'rb')

    @property
    def ahead(self) -> bool:
        """Whether a worker is there to write the report (else :meth:`write` does it here)."""
        return self._pid is not None

    @property
    def pid(self) -> Optional[int]:
        """The worker's process id (None: there is none, or no more)."""
        return self._pid

    def write(self, scenario: Scenario, run: RunData | Path, output: Path,
              animation: bool = True) -> Report:
        """Write the report of ``run`` or of its bag (:func:`mp_bringup.report.write_report`)."""
        answer = None
        if self._pid is not None:
            try:
                pickle.dump((scenario, run, output, animation), self._jobs)
                self._jobs.close()
                answer = pickle.load(self._answers)
                self._answered = True
            except Exception:  # the worker died, or the job or answer did not pickle
                answer = None
            finally:
                self.close()  # also on Ctrl-C while waiting: the worker is killed
        if answer is not None and answer[0] == 'report':
            return answer[1]
        if answer is not None and answer[0] == 'error':
            raise answer[1]
        return _write_report(scenario, run, output, animation)

    def close(self) -> None:
        """End the worker; a later :meth:`write` writes in this process.

        A worker that has not answered (still importing, writing, or with nothing to do)
        is killed, so that nothing writes into the output once the launcher has gone.
        """
        pid, self._pid = self._pid, None
        for f in (self._jobs, self._answers):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass
        self._jobs = self._answers = None
        if pid is None:
            return
        if not self._answered:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        # Reaped (no zombie): killed, or ending since it answered (os._exit).
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass

    def __enter__(self) -> ReportAhead:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
