"""Figures drawn in child processes, so that matplotlib loads and draws beside other work.

`FigureWorkers` starts its children at once: each imports matplotlib and the plot functions
while the caller imports numba and computes (on a single core then), and later draws its share
of the figures while the caller writes its other files. `python -m thermal_mgmt.plots.workers`
is a child: it reads a pickled list of (function name in `thermal_mgmt.plots.studies`, args)
from stdin and writes ('ok', [return values]) or ('error', message) to stdout. A child whose
stdin closes without a list exits without drawing.
"""
import os
import pickle
import subprocess
import sys
import threading

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class FigureWorkers:
    """`count` child processes drawing figures; use as a context manager (children end)."""

    def __init__(self, count=2):
        path = os.pathsep.join(p for p in (_ROOT, os.environ.get('PYTHONPATH')) if p)
        self._children = [
            subprocess.Popen([sys.executable, '-m', __name__], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             env=dict(os.environ, PYTHONPATH=path))
            for _ in range(count)]

    def __enter__(self):
        return self

    def __exit__(self, error, *_):
        self.close(kill=error is not None)

    def shares(self):
        """(k, n) for each child: the share argument of `plots.studies.plot_montecarlo`."""
        return [(k, len(self._children)) for k in range(len(self._children))]

    def send(self, calls):
        """Hand (function name, args) calls to the children in turn, without waiting for them.

        Threads write the pickles: a child still importing matplotlib does not read yet.
        """
        count = len(self._children)
        self._count = len(calls)
        self._writers = [threading.Thread(target=_write, args=(child.stdin, calls[i::count]),
                                          daemon=True)
                         for i, child in enumerate(self._children)]
        for writer in self._writers:
            writer.start()

    def results(self):
        """The return values of the sent calls, in their order; RuntimeError if one failed."""
        count = len(self._children)
        results, errors = [None] * self._count, []
        for i, (child, writer) in enumerate(zip(self._children, self._writers)):
            try:
                status, detail = pickle.load(child.stdout)
            except EOFError:
                status, detail = 'error', f'a figure process exited with code {child.wait()}'
            writer.join()
            if status == 'ok':
                results[i::count] = detail
            else:
                errors.append(detail)
        if errors:
            raise RuntimeError('drawing the figures failed: ' + '; '.join(errors))
        return results

    def close(self, kill=False):
        """Reap the children; `kill` ends those still drawing (an error or Ctrl-C above)."""
        for child in self._children:
            if kill and child.poll() is None:
                child.kill()
            elif not child.stdin.closed:
                child.stdin.close()   # a child still waiting for work exits
        for child in self._children:
            child.wait()
            for stream in (child.stdin, child.stdout):
                try:
                    stream.close()
                except (OSError, ValueError):   # a writer thread's pipe to a killed child
                    pass


def _write(stream, calls):
    try:
        pickle.dump(calls, stream)
        stream.close()
    except (BrokenPipeError, ValueError):   # the child died or was ended: `results` reports
        pass


def _serve():
    from thermal_mgmt.plots import studies
    try:
        calls = pickle.load(sys.stdin.buffer)
    except EOFError:
        return 0
    try:
        answer = ('ok', [getattr(studies, name)(*args) for name, args in calls])
    except Exception as exc:     # sent to the parent, which raises it
        answer = ('error', f'{type(exc).__name__}: {exc}')
    pickle.dump(answer, sys.stdout.buffer)
    sys.stdout.flush()
    return 0


if __name__ == '__main__':
    try:
        code = _serve()
    except KeyboardInterrupt:    # Ctrl-C reaches the whole process group: the parent reports
        code = 130
    os._exit(code)   # the figures are written: no interpreter teardown for the parent to wait on
