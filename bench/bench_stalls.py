"""What causes each stall of the real-time graph: every late period, attributed to one cause.

    .venv/bin/python bench/bench_stalls.py [--duration 120] [--load N] [--cpu-affinity 1]
                                           [--no-perf] [--json]

Runs the graph in real time (one process per node, real-time on, recorder on) for --duration
seconds with the ring on --cpu-affinity (default: the last CPU). Beside it:
- a sampler at SCHED_FIFO 90 reads every CPU's steal time from /proc/stat every 2 ms (the
  hypervisor running something else instead of this VM's vCPU);
- `perf record -e sched:sched_switch` on the ring's CPUs (clock CLOCK_MONOTONIC), unless
  --no-perf or perf is missing: who held the ring's CPU when.
Every stall of the bag's plant ticks (an interval over 1.5 periods: skipped ticks) and every step
closed without its answer (the answer after the next tick) is a window; each window gets the
first cause that holds:
- `steal`: the ring's CPUs lost steal time inside the window;
- `other_realtime`: a real-time thread of another process ran >= 1 ms on the ring's CPUs;
- `normal_task`: a SCHED_OTHER thread ran >= 2 ms there (real-time throttling: the kernel keeps
  5 % of each second for normal tasks, or a normal task inside a non-preemptible kernel path);
- `graph`: the graph's own threads held the CPU for most of the window (a node busy past its
  period);
- `idle`: the ring's CPUs were idle for most of it (a wake-up that came late);
- `unexplained`: none of these (no perf: every window that is not steal).
Prints the count of windows and of missed periods per cause.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common
import numpy as np

from thermal_mgmt import analysis, realtime
from thermal_mgmt.graph.launcher import RunOptions, run_graph

PERIOD_S = 0.01
CAUSES = ('steal', 'other_realtime', 'normal_task', 'graph', 'idle', 'unexplained')
# the sampler: FIFO 90 where permitted, /proc/stat's per-CPU steal (USER_HZ ticks) every 2 ms
_SAMPLER = '''import os, sys, time
out, end = open(sys.argv[1], 'w'), float(sys.argv[2])
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))
except OSError:
    pass
try:
    while time.monotonic() < end:
        with open('/proc/stat') as f:
            rows = [r.split() for r in f.read().splitlines() if r[:3] == 'cpu' and r[3] != ' ']
        out.write(f'{time.monotonic():.6f} ' + ' '.join(r[8] for r in rows) + '\\n')
        time.sleep(0.002)
except KeyboardInterrupt:
    pass
out.close()
'''


def _windows(series):
    """(start_s, end_s, missed periods) of every stall, on the wall clock of the stamps."""
    stamps = series.stamps_ns / 1e9
    answers = series.answer_stamps_ns / 1e9
    out = []
    gaps = np.diff(stamps)
    for k in np.nonzero(gaps > 1.5 * PERIOD_S)[0]:
        out.append((stamps[k], stamps[k + 1], int(round(gaps[k] / PERIOD_S)) - 1))
    first = np.searchsorted(answers, stamps[:-1], side='left')
    for k in np.nonzero(first < answers.size)[0]:
        if answers[first[k]] >= stamps[k + 1] and gaps[k] <= 1.5 * PERIOD_S:
            out.append((stamps[k], answers[first[k]], 1))
    return sorted(out)


def _steal(path, cpus):
    rows = np.loadtxt(path, ndmin=2)
    return rows[:, 0], rows[:, 1 + np.array(cpus)].sum(axis=1) * 1000.0 / os.sysconf('SC_CLK_TCK')


def _segments(perf_data, ours):
    """[(start, end, cls, pid)] of who ran on the recorded CPUs: graph, other_rt, normal, idle."""
    text = subprocess.run(['perf', 'script', '-i', perf_data, '-F', 'cpu,pid,time,trace'],
                          capture_output=True, text=True).stdout
    last = {}
    segs = []
    for line in text.splitlines():
        head, _, trace = line.partition('prev_comm=')
        parts = head.split()
        if len(parts) < 3 or 'prev_prio=' not in trace:
            continue
        pid, cpu, t = int(parts[0]), parts[1], float(parts[2].rstrip(':'))
        prio = int(trace.split('prev_prio=')[1].split()[0])
        start = last.get(cpu)
        last[cpu] = t
        if start is None:
            continue
        cls = ('idle' if pid == 0 else 'graph' if pid in ours else
               'other_rt' if prio < 100 else 'normal')
        segs.append((start, t, cls, pid))
    return segs


def attribute(windows, offset_s, steal, segs, names=None):
    """{cause: [windows, missed periods]}, {node: graph windows it held longest}.

    Times of `windows` + offset_s = CLOCK_MONOTONIC; `names` maps the graph's pids to nodes.
    """
    t_steal, steal_ms = steal
    starts = np.array([s[0] for s in segs]) if segs else np.zeros(0)
    out = {c: [0, 0] for c in CAUSES}
    holders = {}
    for a, b, missed in windows:
        a, b = a + offset_s, b + offset_s
        # a window after the sampler's last row (it can stop before the run's end) reads the last
        i, j = np.minimum(np.searchsorted(t_steal, [a - 0.004, b + 0.004]), len(t_steal) - 1)
        if steal_ms[j] > steal_ms[i]:
            cause = 'steal'
        elif segs:
            held = {'graph': 0.0, 'other_rt': 0.0, 'normal': 0.0, 'idle': 0.0}
            by_pid = {}
            for s0, s1, cls, pid in segs[max(np.searchsorted(starts, a - 1.0), 0):
                                         np.searchsorted(starts, b)]:
                share = max(0.0, min(s1, b) - max(s0, a))
                held[cls] += share
                if cls == 'graph':
                    by_pid[pid] = by_pid.get(pid, 0.0) + share
            cause = ('other_realtime' if held['other_rt'] >= 0.001 else
                     'normal_task' if held['normal'] >= 0.002 else
                     'graph' if held['graph'] >= held['idle'] and held['graph'] > 0 else
                     'idle' if held['idle'] > 0 else 'unexplained')
        else:
            cause = 'unexplained'
        out[cause][0] += 1
        out[cause][1] += missed
        if cause == 'graph':
            name = (names or {}).get(max(by_pid, key=by_pid.get), 'launcher')
            holders[name] = holders.get(name, 0) + 1
    return out, holders


def main():
    """Run, attribute, print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=120.0, help='seconds (default 120)')
    ap.add_argument('--load', type=int, default=0, help='busy-loop processes (default 0)')
    ap.add_argument('--cpu-affinity', default=str(os.cpu_count() - 1),
                    help='the ring\'s CPUs (default: the last CPU)')
    ap.add_argument('--no-perf', action='store_true', help='steal only, no perf')
    ap.add_argument('--json', action='store_true')
    _common.add_options(ap)
    args = ap.parse_args()
    if args.smoke:
        args.duration = 3.0
    cpus = realtime.parse_cpus(args.cpu_affinity)
    work = Path(tempfile.mkdtemp(prefix='bench_stalls_'))
    end = time.monotonic() + args.duration + 120
    helpers = [subprocess.Popen([sys.executable, '-c', _SAMPLER, str(work / 'steal.txt'),
                                 repr(end)], start_new_session=True)]
    use_perf = not args.no_perf and shutil.which('perf') is not None
    if use_perf:
        helpers.append(subprocess.Popen(
            ['perf', 'record', '-q', '-e', 'sched:sched_switch', '-k', 'CLOCK_MONOTONIC',
             '-C', ','.join(map(str, cpus)), '-o', str(work / 'perf.data')],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
    busy = [subprocess.Popen([sys.executable, '-c', 'import time\nend = time.monotonic() + '
                              f'{args.duration + 60}\nwhile time.monotonic() < end: pass'],
                             start_new_session=True) for _ in range(args.load)]
    ours, names = set(), {}

    def started(run):
        for name, pid in run.processes.pids().items():
            names[pid] = name
            ours.add(pid)
        ours.add(os.getpid())

    offset_s = time.monotonic() - time.time()
    try:
        result = run_graph(RunOptions(controller='ff_pid', rate=1.0, laps=1000,
                                      max_steps=int(round(args.duration / PERIOD_S)),
                                      bag_dir=str(work / 'bag'), realtime='on',
                                      cpu_affinity=args.cpu_affinity, on_started=started,
                                      progress=lambda text: print(f'  {text}', file=sys.stderr)))
    finally:
        for p in busy:
            p.kill()
        for p in helpers:
            p.send_signal(signal.SIGINT)
        for p in helpers + busy:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
    if result.interrupted:
        raise SystemExit(130)
    series = analysis.read_run(work / 'bag')
    windows = _windows(series)
    steal = _steal(work / 'steal.txt', cpus)
    segs = _segments(str(work / 'perf.data'), ours) if use_perf else []
    out, holders = attribute(windows, offset_s, steal, segs, names)
    periods = len(series.stamps_ns)
    report = {'duration_s': args.duration, 'load': args.load, 'ring_cpus': cpus,
              'perf': use_perf, 'periods': periods,
              'missed_periods': analysis.timing_metrics(series)['missed_periods'],
              'causes': {c: {'windows': w, 'missed_periods': m} for c, (w, m) in out.items()},
              'graph_stalls_by_node': holders}
    shutil.rmtree(work, ignore_errors=True)
    _common.save(args, 'bench_stalls', report)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f'{args.duration:.0f} s, --load {args.load}, ring on CPUs {args.cpu_affinity}, '
          f'{periods} periods, {report["missed_periods"]} missed (analysis.timing_metrics)')
    print(f'  {"cause":16s} {"stalls":>7s} {"missed periods":>15s}')
    for c in CAUSES:
        print(f'  {c:16s} {out[c][0]:7d} {out[c][1]:15d}')
    if holders:
        print('  graph stalls by the node that held the CPU longest: '
              + ', '.join(f'{n} {k}' for n, k in sorted(holders.items(), key=lambda x: -x[1])))


if __name__ == '__main__':
    main()
