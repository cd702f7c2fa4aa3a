"""Batches of independent runs on Dask: a local cluster of worker processes, or the user's own.

`run_batch(tasks)` runs a list of `Task(function, args)` (both must pickle: module-level functions
and plain data) and returns their results in input order. By default it starts a
`dask.distributed.LocalCluster` of worker processes on this machine (one single-threaded worker
per core: the runs are CPU-bound Python/numba, so threads would share one GIL) and closes it when
the batch ends, fails or is interrupted, so no worker outlives the call. With `scheduler` it
connects to a scheduler the user already runs (`tcp://host:8786`) and leaves that cluster alone.

A task that raises makes the whole batch raise that exception (a `UserError` keeps its one-line
message); the other tasks are cancelled.
"""
import logging
import os
import sys
from dataclasses import dataclass, field

from thermal_mgmt.errors import UserError

# A worker that starts a compiled parallel kernel would otherwise spawn one numba thread per core
# in every worker: with one worker per core that oversubscribes the machine.
_WORKER_ENV = {'NUMBA_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
               'OPENBLAS_NUM_THREADS': '1'}
CONNECT_TIMEOUT_S = 10.0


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


def progress_bar(total, label, unit='run'):
    """A tqdm bar on stderr (shown on a terminal, or when THERMAL_MGMT_PROGRESS=1)."""
    from tqdm import tqdm
    return tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False,
                disable=not sys.stderr.isatty() and os.environ.get('THERMAL_MGMT_PROGRESS') != '1',
                dynamic_ncols=True)


def _local_cluster(workers):
    from distributed import LocalCluster
    if workers < 1:
        raise UserError(f'--workers {workers}: must be >= 1')
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=None, host='127.0.0.1', silence_logs=logging.ERROR,
                        env=dict(_WORKER_ENV))


def _connect(scheduler):
    from distributed import Client
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f'--scheduler {scheduler}: cannot connect ({reason}); expected the '
                        f'address of a running dask scheduler, e.g. tcp://127.0.0.1:8786'
                        ) from None


def run_batch(tasks, workers=None, scheduler=None, progress=None, weights=None):
    """Results of `tasks` (a sequence of Task) in input order, computed on Dask workers.

    `workers`: size of the local cluster (default: one per core); ignored with `scheduler`, the
    address of a running scheduler. `progress(n)` is called as tasks finish with their weight
    (`weights[i]`, default 1 each).
    """
    tasks = list(tasks)
    if not tasks:
        return []
    weights = [1] * len(tasks) if weights is None else list(weights)
    if scheduler:
        client, cluster = _connect(scheduler), None
    else:
        from distributed import Client
        cluster = _local_cluster(default_workers() if workers is None else int(workers))
        client = Client(cluster)
    try:
        return _gather(client, tasks, progress, weights)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _gather(client, tasks, progress, weights):
    from distributed import as_completed
    # pure=False: two equal tasks are two runs (a run may depend on more than its arguments).
    futures = [client.submit(_call, task, pure=False) for task in tasks]
    index = {future.key: i for i, future in enumerate(futures)}
    results = [None] * len(tasks)
    try:
        for future in as_completed(futures):
            i = index[future.key]
            results[i] = future.result()  # re-raises the task's exception
            future.release()
            if progress is not None:
                progress(weights[i])
    except BaseException:
        client.cancel(futures)
        raise
    return results
