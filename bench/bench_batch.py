"""Throughput of the batch module (thermal_mgmt.batch): two worker processes against one.

Each task is one closed-loop run (pid, the shipped lap) through `PlantLoop` on the detailed plant
when it is available (`--plant`), else on the lumped plant with enough laps per task to amortise
Dask's per-task overhead. Both clusters are started and warmed up first; then rounds alternate
between them (the machine is shared: alternation spreads a change of load over both), and the
median ratio of batch times is reported.

Beside the wall times it prints the CPU time each task used in its worker (process time: what
the run itself costs, including cache and memory stalls) and the machine's load and steal
over the rounds. Equal CPU per task with one and two workers means the batch adds nothing per
task and the workers do not slow each other down; a wall ratio below 2 is then the CPU the
machine gave the second worker, not the code's.

    .venv/bin/python bench/bench_batch.py [--tasks 4] [--laps 2] [--rounds 3] [--plant lumped]
    .venv/bin/python bench/bench_batch.py --spin 30000000   # the platform's ceiling, same tasks

It also prints the CPU (user + sys) of every process of the run over each cluster's batches: the
main process (client, scheduler and the workers' nannies) and every worker; the other
cluster's workers idle meanwhile.

Target: two workers >= 1.6x the throughput of one.
"""
import argparse
import os
import statistics
import time

import _common

from thermal_mgmt import batch, paths
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config


def one_run(plant_kind, laps, target_k):
    """A batch task: `laps` laps of pid on a fresh plant; (lap mean K, set-up s, run CPU s)."""
    from thermal_mgmt.model.factory import make_plant
    from thermal_mgmt.model.plant_loop import PlantLoop
    started = time.process_time()
    config = load_config(paths.default_config_path())
    loop = PlantLoop(config, load_lap(paths.default_lap_path()), make_plant(config, plant_kind))
    ready = time.process_time()
    mean = loop.run('pid', target_k=target_k, laps=laps).metrics['mean_temperature_k']
    return mean, ready - started, time.process_time() - ready


def spin_run(iterations):
    """A batch task of pure-Python arithmetic (no memory traffic): (sum, 0, run CPU s).

    With `--spin` it measures the platform's ceiling: the ratio two busy processes get here.
    """
    started = time.process_time()
    total = 0
    for i in range(iterations):
        total += i * i % 7
    return total, 0.0, time.process_time() - started


def _tree_cpu():
    """{pid: (name, user s, sys s)} of this process and its descendants (workers)."""
    import psutil
    me = psutil.Process()
    out = {}
    for proc in [me, *me.children(recursive=True)]:
        try:
            times = proc.cpu_times()
            out[proc.pid] = (proc.name() if proc is not me else 'main: client, scheduler, nannies',
                             times.user, times.system)
        except psutil.NoSuchProcess:
            pass
    return out


def _roles(clusters):
    """{pid: role} of every cluster's workers (their nannies run in this process)."""
    return {pid: f'{workers}-worker cluster: worker'
            for workers, cluster in clusters.items()
            for pid in cluster.client.run(os.getpid).values()}


def _cpu_jiffies():
    """(busy, steal) jiffies of the whole machine (/proc/stat), None where it is not Linux."""
    try:
        with open('/proc/stat', encoding='ascii') as stream:
            fields = [int(v) for v in stream.readline().split()[1:]]
    except OSError:
        return None
    return sum(fields[:3]) + sum(fields[5:7]), fields[7]


def _default_plant():
    try:
        from thermal_mgmt.model.factory import make_plant
        make_plant(load_config(paths.default_config_path()), 'detailed')
        return 'detailed'
    except Exception:  # noqa: BLE001 - the detailed plant is not built (yet): fall back
        return 'lumped'


def main():
    """Run the benchmark and print the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--tasks', type=int, default=4)
    parser.add_argument('--laps', type=int, default=None,
                        help='laps per task (default: 1 detailed, 2 lumped)')
    parser.add_argument('--rounds', type=int, default=3,
                        help='alternating rounds of both clusters (the median ratio is reported)')
    parser.add_argument('--plant', default=None, help='plant kind (default: detailed if built)')
    parser.add_argument('--spin', type=int, default=None, metavar='ITERATIONS',
                        help='tasks of pure-Python arithmetic instead of plant runs (the ceiling)')
    _common.add_options(parser, figures=False)
    args = parser.parse_args()
    if args.smoke:     # both clusters, one round of two lumped one-lap tasks
        args.tasks, args.rounds, args.laps, args.plant = 2, 1, 1, args.plant or 'lumped'
    plant = 'spin' if args.spin else args.plant or _default_plant()
    laps = args.laps or (1 if plant == 'detailed' else 2)
    if args.spin:
        tasks = [batch.Task(spin_run, (args.spin + i,)) for i in range(args.tasks)]
    else:
        tasks = [batch.Task(one_run, (plant, laps, 400.0 + i)) for i in range(args.tasks)]
    with batch.Cluster(workers=1) as one, batch.Cluster(workers=2) as two:
        clusters = {1: one, 2: two}
        for cluster in clusters.values():
            if not args.spin:
                cluster.client.run(one_run, plant, 1, 400.0)   # imports and set-up in every worker
        roles = _roles(clusters)
        times, results, cpu = {1: [], 2: []}, {}, {1: [], 2: []}
        used = {1: {}, 2: {}}   # pid -> (name, user s, sys s) summed over a cluster's batches
        load_before, jiffies_before = os.getloadavg()[0], _cpu_jiffies()
        for round_index in range(args.rounds):
            # Alternate the order so that a change of the machine's load hits both alike.
            for workers in ((1, 2) if round_index % 2 == 0 else (2, 1)):
                before = _tree_cpu()
                started = time.perf_counter()
                out = clusters[workers].run(tasks)
                times[workers].append(time.perf_counter() - started)
                for pid, (name, user, sys_s) in _tree_cpu().items():
                    if pid in before:
                        _, u0, s0 = before[pid]
                        _, u1, s1 = used[workers].get(pid, (name, 0.0, 0.0))
                        used[workers][pid] = (name, u1 + user - u0, s1 + sys_s - s0)
                results[workers] = [r[0] for r in out]
                cpu[workers] += [r[1:] for r in out]
        load_after, jiffies_after = os.getloadavg()[0], _cpu_jiffies()
    assert results[1] == results[2], 'the two batches disagree'
    for workers in (1, 2):
        wall = sum(times[workers])
        print(f'{workers} worker(s), CPU over its batches ({wall:.1f} s wall), user + sys:')
        for pid, (name, user, sys_s) in sorted(used[workers].items()):
            print(f'  {roles.get(pid, name):<30} {user:7.2f} + {sys_s:5.2f} s = '
                  f'{100 * (user + sys_s) / wall:5.1f} % of the wall time')
    for workers in (1, 2):
        best = statistics.median(times[workers])
        setup = statistics.median(c[0] for c in cpu[workers])
        run = statistics.median(c[1] for c in cpu[workers])
        print(f'{workers} worker(s): {len(tasks)} tasks ({plant}, {laps} lap(s) each), median '
              f'{best:.2f} s = {len(tasks) / best:.3f} tasks/s (rounds: '
              f'{", ".join(f"{t:.2f}" for t in times[workers])} s); CPU per task: set-up '
              f'{setup:.2f} s, run {run:.2f} s')
    ratios = [a / b for a, b in zip(times[1], times[2])]
    print(f'throughput ratio 2 workers / 1 worker: median {statistics.median(ratios):.2f} '
          f'(rounds: {", ".join(f"{r:.2f}" for r in ratios)}; target >= 1.6)')
    cpu_ratio = (statistics.median(c[1] for c in cpu[2])
                 / statistics.median(c[1] for c in cpu[1]))
    print(f'CPU per run, 2 workers / 1 worker: {cpu_ratio:.2f} (1.00: no slow-down per task)')
    text = f'machine: load average {load_before:.1f} before, {load_after:.1f} after'
    if jiffies_before and jiffies_after:
        busy = jiffies_after[0] - jiffies_before[0]
        steal = jiffies_after[1] - jiffies_before[1]
        total = busy + steal
        text += f'; steal {100 * steal / max(total, 1):.1f} % of the busy time over the rounds'
    print(text)


if __name__ == '__main__':
    main()
