"""Figures drawn in a child process, so that matplotlib loads and draws beside other work.

`FigureWorkers` starts one figure process at once: it imports matplotlib and the plot functions
while the caller imports numba (a single core's work then). When the calls arrive it forks a
drawer for each call but the last, which it runs itself, so the figures are drawn in parallel
while the caller writes its other files, and matplotlib is imported once, not once per drawer
(that import is most of a drawer's start).
`python -m thermal_mgmt.plots.workers` is the figure process: it reads a pickled list of
(function name in `thermal_mgmt.plots.studies`, args) from stdin and writes ('ok', [return
values]) or ('error', message) to stdout. A figure process whose stdin closes without a list
exits without drawing. It runs in a process group of its own, so that ending it ends its
drawers too (Ctrl-C reaches the caller, which ends the group).
"""
import os
import pickle
import signal
import subprocess
import sys
import threading

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class FigureWorkers:
    """A figure process drawing `count` calls in parallel; use as a context manager (it ends)."""

    def __init__(self, count=2):
        path = os.pathsep.join(p for p in (_ROOT, os.environ.get('PYTHONPATH')) if p)
        self._count = count
        self._child = subprocess.Popen([sys.executable, '-m', __name__], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                       env=dict(os.environ, PYTHONPATH=path),
                                       start_new_session=True)
        self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, error, *_):
        self.close(kill=error is not None)

    def shares(self):
        """(k, n) for each drawer: the share argument of `plots.studies.plot_montecarlo`."""
        return [(k, self._count) for k in range(self._count)]

    def send(self, calls):
        """Hand (function name, args) calls to the figure process, without waiting for it.

        A thread writes the pickle: a figure process still importing matplotlib does not read.
        """
        self._writer = threading.Thread(target=_write, args=(self._child.stdin, calls),
                                        daemon=True)
        self._writer.start()

    def results(self):
        """The return values of the sent calls, in their order; RuntimeError if one failed."""
        try:
            status, detail = pickle.load(self._child.stdout)
        except EOFError:
            status, detail = 'error', f'the figure process exited with code {self._child.wait()}'
        self._writer.join()
        if status != 'ok':
            raise RuntimeError('drawing the figures failed: ' + detail)
        return detail

    def close(self, kill=False):
        """Reap the figure process; `kill` ends it and its drawers (an error or Ctrl-C above)."""
        if kill:   # before the wait: until it is reaped, its id names only its group
            try:
                os.killpg(self._child.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        elif not self._child.stdin.closed:
            self._child.stdin.close()   # a figure process still waiting for work exits
        self._child.wait()
        for stream in (self._child.stdin, self._child.stdout):
            try:
                stream.close()
            except (OSError, ValueError):   # the writer thread's pipe to a killed process
                pass


def _write(stream, calls):
    try:
        pickle.dump(calls, stream)
        stream.close()
    except (BrokenPipeError, ValueError):   # the process died or was ended: `results` reports
        pass


def _call(studies, name, args):
    try:
        return 'ok', getattr(studies, name)(*args)
    except Exception as exc:     # sent to the caller, which raises it
        return 'error', f'{type(exc).__name__}: {exc}'


def _draw(studies, calls):
    """Run the calls in parallel: the last here, each other one in a forked drawer."""
    drawers = []
    for name, args in calls[:-1]:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:   # the drawer: answer, and never return into the loop
            code = 1
            try:
                os.close(read)
                with os.fdopen(write, 'wb') as stream:
                    pickle.dump(_call(studies, name, args), stream)
                code = 0
            finally:
                os._exit(code)
        os.close(write)
        drawers.append((pid, read))
    mine = [_call(studies, *calls[-1])] if calls else []
    answers = []
    for pid, read in drawers:
        with os.fdopen(read, 'rb') as stream:
            try:
                answers.append(pickle.load(stream))
            except EOFError:
                answers.append(('error', f'a drawer exited with status {os.waitpid(pid, 0)[1]}'))
                continue
        os.waitpid(pid, 0)
    answers += mine
    errors = [detail for status, detail in answers if status != 'ok']
    if errors:
        return 'error', '; '.join(errors)
    return 'ok', [detail for _, detail in answers]


def _serve():
    from thermal_mgmt.plots import studies
    try:
        calls = pickle.load(sys.stdin.buffer)
    except EOFError:
        return 0
    pickle.dump(_draw(studies, calls), sys.stdout.buffer)
    sys.stdout.flush()
    return 0


if __name__ == '__main__':
    try:
        code = _serve()
    except KeyboardInterrupt:
        code = 130
    os._exit(code)   # the figures are written: no interpreter teardown for the caller to wait on
