"""Batch runs on Dask: input order, errors, clean shutdown (Ctrl-C, kill), and `montecarlo
--scheduler` giving the same samples.csv as the run in one process.

Every cluster here is a LocalCluster of two worker processes.
"""
import os
import signal
import sys
import textwrap
import time

import pytest

from conftest import alive, descendants
from thermal_mgmt import batch
from thermal_mgmt.cli import main
from thermal_mgmt.errors import UserError


def _new_workers(before):
    """Live descendants of this process not in `before`, less multiprocessing's resource tracker
    (one per process that used multiprocessing; it ends with its parent)."""
    def tracker(pid):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as stream:
                return b'resource_tracker' in stream.read()
        except OSError:
            return False
    return [p for p in set(descendants(os.getpid())) - before if alive(p) and not tracker(p)]


def _no_worker_left(before, timeout_s=10.0):
    """Wait until no worker of this process is alive (a worker's exit is asynchronous to the
    cluster's close); the ones left at the deadline."""
    deadline = time.monotonic() + timeout_s
    while (left := _new_workers(before)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def _square_and_pid(x):
    return x * x, os.getpid()


def _fail_on(x, bad):
    if x == bad:
        raise UserError(f'run {x}: bad input')
    return x


@pytest.mark.slow
def test_results_in_input_order_from_two_worker_processes():
    before = set(descendants(os.getpid()))
    # Uneven work so that tasks finish out of order.
    results = batch.run_batch([batch.Task(_square_and_pid, (x,)) for x in range(40)], workers=2)
    assert [r[0] for r in results] == [x * x for x in range(40)]
    pids = {r[1] for r in results}
    assert os.getpid() not in pids            # processes, not threads of this one
    assert len(pids) == 2
    assert not _no_worker_left(before)


def _faults_of_allocations(count, size):
    """Minor page faults of `count` arrays of `size` bytes, each freed at once; the trim env."""
    import resource

    import numpy as np
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(count):
        np.ones(size // 8)
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, \
        os.environ.get('MALLOC_TRIM_THRESHOLD_')


@pytest.mark.slow
def test_workers_reuse_freed_memory():
    """A run's step arrays come from the heap again, not from pages faulted in anew each time.

    Dask's default trim setting disables glibc's adaptive mmap threshold: every 1 MiB array
    would then be a fresh mapping, 256 page faults each.
    """
    count, pages = 200, (1 << 20) // os.sysconf('SC_PAGE_SIZE')
    results = batch.run_batch([batch.Task(_faults_of_allocations, (count, 1 << 20))] * 2,
                              workers=2)
    for faults, trim in results:
        assert faults < 0.1 * count * pages, (faults, trim)
        assert trim is None


def _profile_samples_of_busy_task():
    """Samples the worker's statistical profiler took of 0.5 s of this task (after its cycle)."""
    from distributed import get_worker
    started = time.monotonic()
    while time.monotonic() - started < 0.5:
        pass
    # not a wait: the task must outlast the profiler's 1 s cycle for samples to be filed
    time.sleep(1.1)
    worker = get_worker()
    return worker.profile_recent.get('count', 0) + len(worker.profile_history)


@pytest.mark.slow
def test_workers_do_not_profile_the_runs():
    """Dask's profiler (10 ms samples of the task's stack, for a dashboard we do not start)."""
    assert batch.run_batch([batch.Task(_profile_samples_of_busy_task, ())] * 2,
                           workers=2) == [0, 0]


@pytest.mark.slow
def test_a_failing_task_raises_its_error_and_leaves_no_worker():
    before = set(descendants(os.getpid()))
    with pytest.raises(UserError, match='run 3: bad input'):
        batch.run_batch([batch.Task(_fail_on, (x, 3)) for x in range(8)], workers=2)
    assert not _no_worker_left(before)


def _sleep_then(i):
    import time
    time.sleep(30)
    return i


@pytest.mark.slow
def test_a_cluster_without_workers_raises_instead_of_waiting(monkeypatch):
    """Workers gone for good (killed, their nannies told not to restart them): one clear error
    within the documented time, not a batch that waits for ever."""
    monkeypatch.setattr(batch, 'NO_WORKER_TIMEOUT_S', 3.0)
    before = set(descendants(os.getpid()))
    with batch.Cluster(workers=1) as cluster:
        futures_wait = time.monotonic()
        client = cluster.client
        pids = [p for p in descendants(os.getpid()) if p not in before]
        batch._kill_workers(cluster._cluster)
        assert all(_gone_within(pid, 10.0) for pid in pids)
        with pytest.raises(UserError, match='no worker for 3 s with 2 task'):
            cluster.run([batch.Task(_sleep_then, (i,)) for i in range(2)])
        assert time.monotonic() - futures_wait < 3.0 + 10.0 + 2 * batch._WATCH_PERIOD_S
        assert not client.scheduler_info()['workers']


def _gone_within(pid, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not alive(pid):
            return True
        time.sleep(0.05)
    return False


_SLOW_BATCH = textwrap.dedent('''
    import os, sys, time
    from thermal_mgmt import batch

    def work(directory, i):
        open(os.path.join(directory, str(os.getpid())), 'w').close()
        time.sleep(60)
        return i

    if __name__ == '__main__':
        try:
            batch.run_batch([batch.Task(work, (sys.argv[1], i)) for i in range(4)], workers=2)
        except KeyboardInterrupt:
            sys.exit(130)
''')


@pytest.mark.slow
@pytest.mark.parametrize('how', ['ctrl-c', 'sigkill'])
def test_interrupted_batch_leaves_no_process(tmp_path, spawned, how):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) or SIGKILL of the caller."""
    script = tmp_path / 'slow_batch.py'
    script.write_text(_SLOW_BATCH)
    marks = tmp_path / 'pids'
    marks.mkdir()
    proc = spawned.start([sys.executable, str(script), str(marks)])
    deadline = time.monotonic() + 60
    while len(os.listdir(marks)) < 2:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, 'the two workers did not start their tasks'
        time.sleep(0.1)
    tree = spawned.remember_tree(proc)
    workers = [int(name) for name in os.listdir(marks)]
    assert set(workers) <= set(tree)
    os.killpg(proc.pid, signal.SIGINT if how == 'ctrl-c' else signal.SIGKILL)
    code = proc.wait(30)
    assert code == (130 if how == 'ctrl-c' else -signal.SIGKILL)
    deadline = time.monotonic() + 20
    while any(alive(p) for p in tree) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in tree if alive(p)]


def _samples(out):
    with open(os.path.join(out, 'samples.csv'), encoding='utf-8') as stream:
        return stream.read()


@pytest.mark.slow
def test_montecarlo_on_a_scheduler_writes_the_same_samples(tmp_path, capsys):
    from distributed import LocalCluster
    common = ['montecarlo', '--samples', '96', '--laps', '1', '--chunk', '16', '--target', '407',
              '--seed', '3']
    assert main(common + ['--out', str(tmp_path / 'local')]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster:
        assert main(common + ['--out', str(tmp_path / 'dask'), '--scheduler',
                              cluster.scheduler_address, '--json']) == 0
    assert _samples(tmp_path / 'dask') == _samples(tmp_path / 'local')
    assert len(_samples(tmp_path / 'local').splitlines()) == 97


@pytest.mark.slow
def test_montecarlo_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(batch, 'CONNECT_TIMEOUT_S', 1.0)
    code = main(['montecarlo', '--samples', '8', '--laps', '1', '--target', '407', '--out',
                 str(tmp_path / 'mc'), '--scheduler', 'tcp://127.0.0.1:9'])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and '--scheduler tcp://127.0.0.1:9: cannot connect' in lines[0], lines
    assert not (tmp_path / 'mc').exists()
