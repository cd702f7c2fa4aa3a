"""Batches of independent runs on Dask: a local cluster of worker processes, or the user's own.

`run_batch(tasks)` runs a list of `Task(function, args)` (both must pickle: module-level functions
and plain data) and returns their results in input order. By default it starts a
`dask.distributed.LocalCluster` of worker processes on this machine (one single-threaded worker
per core: the runs are CPU-bound Python/numba, so threads would share one GIL) and closes it when
the batch ends, fails or is interrupted (then its workers are killed at once: their running
tasks are of no use), so no worker outlives the call. With `scheduler` it
connects to a scheduler the user already runs (`tcp://host:8786`) and leaves that cluster alone.

A task that raises makes the whole batch raise that exception (a `UserError` keeps its one-line
message); the other tasks are cancelled.
"""
import contextlib
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, field

from thermal_mgmt.errors import UserError

# A worker that starts a compiled parallel kernel would otherwise spawn one numba thread per core
# in every worker: with one worker per core that oversubscribes the machine.
_WORKER_ENV = {'NUMBA_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
               'OPENBLAS_NUM_THREADS': '1'}
# The local cluster's workers, for CPU-bound runs:
# - Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 so that workers hand freed memory back to the
#   system at once; a run allocates and frees its step arrays thousands of times per second, and
#   with that setting every allocation faulted its pages in anew (a quarter more CPU per run).
#   None unsets it: glibc's default then applies.
# - The statistical profiler (for the dashboard, which we do not start) takes the GIL 100 times
#   a second to walk the running task's stack.
_WORKER_CONFIG = {'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None,
                  'distributed.worker.profile.enabled': False}
CONNECT_TIMEOUT_S = 10.0
# A batch whose cluster has had no worker for this long cannot finish: it says so instead of
# waiting for ever (a worker that dies is restarted by its nanny within a second or two).
NO_WORKER_TIMEOUT_S = 30.0
_WATCH_PERIOD_S = 2.0


@dataclass(frozen=True)
class Task:
    """One independent run: `function(*args, **kwargs)`; everything must pickle."""

    function: object
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


def default_workers():
    """One worker per available core."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


def _call(task):
    return task.function(*task.args, **task.kwargs)


@contextlib.contextmanager
def _sigint_ignored():
    """Ignore SIGINT while worker processes are spawned.

    They inherit it (Python keeps an inherited SIG_IGN), so Ctrl-C at a terminal reaches only
    this process, which closes the cluster, instead of every worker printing its own traceback.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _local_cluster(workers):
    import dask
    from distributed import LocalCluster
    if workers < 1:
        raise UserError(f'--workers {workers}: must be >= 1')
    # No dashboard; the scheduler's own HTTP endpoint on a free loopback port (the default
    # 8787 collides with a second cluster and warns).
    with _sigint_ignored(), dask.config.set(_WORKER_CONFIG):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address='127.0.0.1:0', host='127.0.0.1',
                            silence_logs=logging.CRITICAL, env=dict(_WORKER_ENV))


def _kill_workers(cluster):
    """End a failed or interrupted batch's worker processes at once.

    Their running tasks are of no use any more; a graceful close would wait for them (Dask's
    nanny gives a running task 4 s, then kills). `close_gracefully` tells each nanny not to
    restart its worker when the process goes away.
    """
    for nanny in list(cluster.workers.values()):
        nanny.close_gracefully(reason='thermal-mgmt-batch-aborted')
        if nanny.pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(nanny.pid, signal.SIGKILL)


def _connect(scheduler):
    from distributed import Client
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f'--scheduler {scheduler}: cannot connect ({reason}); expected the '
                        f'address of a running dask scheduler, e.g. tcp://127.0.0.1:8786'
                        ) from None


class Cluster:
    """A context for batches: a LocalCluster started on entry and closed on exit, or `scheduler`.

    `workers`: size of the local cluster (default: one per core); ignored with `scheduler`, the
    address of a running scheduler, whose cluster is left running.
    """

    def __init__(self, workers=None, scheduler=None):
        self.workers = default_workers() if workers is None else int(workers)
        self.scheduler = scheduler
        self._client = self._cluster = None

    def __enter__(self):
        if self.scheduler:
            self._client = _connect(self.scheduler)
            return self
        from distributed import Client
        self._cluster = _local_cluster(self.workers)
        try:
            self._client = Client(self._cluster)
        except BaseException:
            self._cluster.close()
            raise
        return self

    def __exit__(self, exc_type, exc, traceback):
        if exc_type is not None and self._cluster is not None:
            _kill_workers(self._cluster)
        try:
            self._client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()
        return False

    @property
    def client(self):
        """The dask.distributed Client (e.g. `client.run(f)` on every worker)."""
        return self._client

    def run(self, tasks, progress=None, weights=None):
        """Results of `tasks` (a sequence of Task) in input order.

        `progress(n)` is called as each task finishes with its weight (`weights[i]`, default 1).
        """
        tasks = list(tasks)
        weights = [1] * len(tasks) if weights is None else list(weights)
        return _gather(self._client, tasks, progress, weights)


def run_batch(tasks, workers=None, scheduler=None, progress=None, weights=None):
    """Results of `tasks` in input order, on a Cluster(workers, scheduler) for this batch only."""
    tasks = list(tasks)
    if not tasks:
        return []
    with Cluster(workers, scheduler) as cluster:
        return cluster.run(tasks, progress, weights)


def _gather(client, tasks, progress, weights):
    from distributed import wait
    # pure=False: two equal tasks are two runs (a run may depend on more than its arguments).
    futures = [client.submit(_call, task, pure=False) for task in tasks]
    index = {future.key: i for i, future in enumerate(futures)}
    results = [None] * len(tasks)
    pending = set(futures)
    no_worker_since = None
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=_WATCH_PERIOD_S,
                                     return_when='FIRST_COMPLETED')
            except TimeoutError:
                no_worker_since = _check_workers(client, no_worker_since, len(pending))
                continue
            no_worker_since = None
            for future in sorted(done, key=lambda f: index[f.key]):
                i = index[future.key]
                results[i] = future.result()  # re-raises the task's exception
                future.release()
                if progress is not None:
                    progress(weights[i])
    except BaseException:
        client.cancel(futures)
        raise
    return results


def _check_workers(client, since, pending):
    """Since when the cluster has had no worker (None while it has one); raises at the limit."""
    if client.scheduler_info().get('workers'):
        return None
    now = time.monotonic()
    since = now if since is None else since
    if now - since > NO_WORKER_TIMEOUT_S:
        raise UserError(f'the Dask cluster has had no worker for {NO_WORKER_TIMEOUT_S:g} s with '
                        f'{pending} task(s) left (its worker processes died or were killed)')
    return since
