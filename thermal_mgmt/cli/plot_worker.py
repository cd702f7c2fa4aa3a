"""`run --plot`'s figure, drawn by a process of its own that was started with the run.

The figure comes after the bag is closed, and matplotlib's import alone is most of a second of
CPU: a worker started before the graph imports it on the other core while the graph runs (a
lock-step graph in one process keeps one core busy), then draws the bag's figure when asked
(`cli.bags.draw_bag_plot`, as `plot BAG` does). One request per line on its stdin, one answer
per line on its stdout (JSON); its stdin's end (the command's end, however it ends) ends it.

    with PlotWorker() as worker:
        ...                                  # the run
        worker.draw(bag, 'run.png')          # a UserError as `plot BAG` would raise it
"""
import json
import os
import signal
import subprocess
import sys

from thermal_mgmt.errors import UserError

# how long the worker may take for one figure, and to exit once its stdin closed (s)
DRAW_TIMEOUT_S = 120.0
EXIT_TIMEOUT_S = 5.0


class PlotWorker:
    """The client: starts the worker, asks for figures, ends it."""

    def __init__(self):
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'thermal_mgmt.cli.plot_worker'], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True, bufsize=1)

    def draw(self, bag, output):
        """Write the lap figure of `bag` to `output` (a UserError for what `plot` refuses)."""
        try:
            self.proc.stdin.write(json.dumps({'bag': str(bag), 'output': str(output)}) + '\n')
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except (BrokenPipeError, OSError):
            line = ''
        try:
            answer = json.loads(line)
        except ValueError:
            raise UserError(f'--plot {output}: the plotting process ended without a figure '
                            f'(exit code {self.proc.poll()})') from None
        if answer.get('error'):
            raise UserError(answer['error'])

    def close(self):
        """End the worker (its stdin closes); killed if it does not exit."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def main():
    """The worker: import the plotting, then draw each requested figure until stdin ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the command's: it closes stdin
    # the answers keep the pipe to themselves: anything else written to stdout (a library's
    # print, a native library on descriptor 1) goes to stderr
    answers = os.fdopen(os.dup(1), 'w', encoding='utf-8')
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    import thermal_mgmt.plots.lap  # noqa: F401 - matplotlib, before the first request
    from thermal_mgmt.cli.bags import draw_bag_plot
    for line in sys.stdin:
        try:
            request = json.loads(line)
            draw_bag_plot(request['bag'], request['output'])
            answer = {'ok': True}
        except UserError as exc:
            answer = {'error': str(exc)}
        except Exception as exc:  # noqa: BLE001 - the command says it in one line
            answer = {'error': f'--plot: {type(exc).__name__}: {exc}'}
        answers.write(json.dumps(answer) + '\n')
        answers.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
