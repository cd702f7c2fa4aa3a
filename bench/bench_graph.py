"""Benchmark of the node graph: real-time quality at 10 ms under load, lock-step speed.

    .venv/bin/python bench/bench_graph.py [--duration 60] [--load N] [--realtime on|off|both]
                                          [--cpu-affinity LIST] [--skip-realtime]
                                          [--skip-lockstep] [--json]

1. Real time (`--rate 1`), one process per node, all five candidates, the recorder on, for
   --duration seconds of the default lap, with N busy-loop processes at normal priority competing
   for the CPUs (`--load N`; bounded in time, always stopped), once per --realtime mode (both:
   on and off, printed side by side). The ring runs on the CPUs of --cpu-affinity (default: the
   last CPU; the recorder and the launcher on the others; '' = anywhere). Figures from the run's
   bag, as `analyze` computes them from the nodes' own stamps (analysis.timing_metrics): plant
   period jitter |period - 10 ms| (p50/p99/max), sensor-to-actuator latency (T_k stamp -> the
   pump's answer stamp, p50/p99/max), missed periods (skipped ticks + steps closed without the
   answer); the nodes' own overrun counts; CPU of all node processes (utime+stime over the run,
   % of one core).
2. Lock-step real-time factor over one default lap (114 s), multi-process and --single-process:
   the run alone, and from the call to the lap's last step (planning and start-up included; the
   stop and the metrics from the bag after it are reported apart).

See bench/bench_floor.py for what bare rclpy rings reach on the same machine.
"""
import argparse
import json
import os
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

TARGETS = {'period_jitter_p99_ms': 0.2, 'period_jitter_max_ms': 5.0,
           'sensor_to_actuator_p99_ms': 2.0, 'missed_pct': 0.02, 'cpu_pct_of_one_core': 35.0}
# a busy loop that ends itself at a deadline (argv[1], monotonic s) even if nobody stops it
_BUSY = 'import sys, time\nend = float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n'


class Load:
    """N busy-loop processes at normal priority; killed on exit, on the bench's death too."""

    def __init__(self, n, seconds):
        self.procs = []
        end = time.monotonic() + seconds
        for _ in range(n):
            self.procs.append(subprocess.Popen(
                [sys.executable, '-c', _BUSY, repr(end)], start_new_session=True,
                preexec_fn=lambda: realtime.set_parent_death_signal(signal.SIGKILL)))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        for p in self.procs:
            p.wait(5)


def _steal_ticks():
    """{cpu: steal ticks} from /proc/stat: time the hypervisor ran something else."""
    out = {}
    for line in Path('/proc/stat').read_text().splitlines():
        name, *fields = line.split()
        if name.startswith('cpu') and name != 'cpu':
            out[name] = int(fields[7])
    return out


def _cpu_ticks(pids, per=None, faults=None):
    total = 0
    for pid in pids:
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])   # utime, stime
        if per is not None:
            per[pid] = int(fields[11]) + int(fields[12])
        if faults is not None:
            faults[pid] = (int(fields[7]), int(fields[9]))   # minor, major page faults
    return total


def _thread_kind(pid, tid, comm):
    if tid == pid:
        return 'main'
    return 'dds' if comm.startswith('dds.') else 'other'


def _threads(pids):
    """{pid: {main|dds|other: [cpu ticks, voluntary context switches]}}: where a node's CPU goes.

    The main thread runs the executor and every callback; Fast DDS's threads receive samples
    (dds.shm.*, dds.udp.*) and run its timed events (dds.ev.*). A voluntary context switch is a
    thread going to sleep: per second, the wake-ups of that thread.
    """
    out = {}
    for pid in pids:
        kinds = out.setdefault(pid, {})
        for task in Path(f'/proc/{pid}/task').glob('*'):
            try:
                fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
                comm = (task / 'comm').read_text().strip()
                status = (task / 'status').read_text()
            except OSError:
                continue
            switches = int(status.split('voluntary_ctxt_switches:')[1].split()[0])
            entry = kinds.setdefault(_thread_kind(pid, int(task.name), comm), [0, 0])
            entry[0] += int(fields[11]) + int(fields[12])
            entry[1] += switches
    return out


def _thread_figures(before, after, hz, span):
    """{kind: (% of one core, wake-ups/s)} per process from two _threads snapshots."""
    return {kind: (round(100.0 * (t1 - before.get(kind, (0, 0))[0]) / hz / span, 1),
                   round((w1 - before.get(kind, (0, 0))[1]) / span))
            for kind, (t1, w1) in after.items()}


def realtime_run(duration_s, controller, mode, load, cpus):
    """One real-time run; its timing from the bag, CPU and the nodes' overrun counts."""
    state = {}

    def started(run):
        state['names'] = {pid: name for name, pid in run.processes.pids().items()}
        state['pids'] = list(state['names'])
        state['per0'], state['per1'], state['flt0'], state['flt1'] = {}, {}, {}, {}
        state['cpu0'] = _cpu_ticks(state['pids'], state['per0'], state['flt0'])
        state['thr0'] = _threads(state['pids'])
        state['steal0'] = _steal_ticks()
        state['t0'] = time.monotonic()

    def finished(run):
        state['cpu1'] = _cpu_ticks(state['pids'], state['per1'], state['flt1'])
        state['thr1'] = _threads(state['pids'])
        state['steal1'] = _steal_ticks()
        state['t1'] = time.monotonic()

    bag = Path(tempfile.mkdtemp(prefix='bench_graph_')) / f'realtime_{mode}'
    steps = int(round(duration_s / 0.01))
    with Load(load, duration_s + 90):
        result = run_graph(RunOptions(controller=controller, rate=1.0, laps=1000,
                                      max_steps=steps, bag_dir=str(bag), realtime=mode,
                                      cpu_affinity=cpus,
                                      on_started=started, on_finished=finished,
                                      progress=lambda text: print(f'  [{mode}] {text}',
                                                                  file=sys.stderr)))
    if result.interrupted or 't1' not in state:
        raise KeyboardInterrupt
    series = analysis.read_run(bag)
    timing = analysis.timing_metrics(series)
    stamps, answers = series.stamps_ns, series.answer_stamps_ns
    first = np.searchsorted(answers, stamps, side='left')
    ok = first < answers.size
    lat = (answers[first[ok]] - stamps[ok]) / 1e6
    hz = os.sysconf('SC_CLK_TCK')
    span = state['t1'] - state['t0']
    stats = {k: v['values'] for k, v in result.stats.items()}
    return dict(
        timing, mode=mode, load=load, duration_s=duration_s, steps=steps, ok=result.ok,
        crashed=result.crashed, controller=controller, processes=len(state['pids']),
        cpu_affinity=cpus,
        sensor_to_actuator_p50_ms=float(np.percentile(lat, 50)),
        sensor_to_actuator_max_ms=float(lat.max()),
        cpu_pct_of_one_core=100.0 * (state['cpu1'] - state['cpu0']) / hz / span,
        cpu_pct_per_node={state['names'][pid]: round(100.0 * (state['per1'].get(pid, 0) - t0)
                                                     / hz / span, 1)
                          for pid, t0 in state['per0'].items()},
        threads_per_node={state['names'][pid]: _thread_figures(state['thr0'].get(pid, {}), kinds,
                                                               hz, span)
                          for pid, kinds in state['thr1'].items()},
        steal_ms_per_cpu={c: (state['steal1'][c] - v) * 1000 // hz
                          for c, v in state['steal0'].items()},
        page_faults_per_node={state['names'][pid]: [b - a for a, b in zip(f0, state['flt1'][pid])]
                              for pid, f0 in state['flt0'].items() if pid in state['flt1']},
        scheduling={n: f'{v.get("sched_policy", "?")} {v.get("sched_priority", "")}'
                    for n, v in stats.items() if 'sched_policy' in v},
        overruns={n: {k: v[k] for k in ('missed_periods', 'late_periods', 'worst_late_ms')}
                  for n, v in stats.items() if 'missed_periods' in v},
        bag=str(bag))


def lockstep(single_process, controller):
    bag = Path(tempfile.mkdtemp(prefix='bench_graph_')) / 'lockstep'
    t0 = time.monotonic()
    result = run_graph(RunOptions(controller=controller, lockstep=True, laps=1,
                                  processes='single' if single_process else 'per-node',
                                  bag_dir=str(bag)))
    wall = time.monotonic() - t0
    sim = result.info['simulated_s']
    # from the call to the lap's last step: planning, start-up and run (stop and metrics excluded)
    to_lap_end = wall - result.wall_s + result.startup_s + result.run_s
    return {'single_process': single_process, 'controller': controller, 'ok': result.ok,
            'simulated_s': sim, 'run_s': result.run_s, 'startup_s': result.startup_s,
            'to_lap_end_s': to_lap_end, 'wall_s': wall,
            'rtf_run': sim / result.run_s if result.run_s else None,
            'rtf_incl_startup': sim / to_lap_end, 'mean_temperature_k':
                result.metrics.get('mean_temperature_k')}


def _table(runs):
    rows = [('period jitter p50 ms', 'period_jitter_p50_ms', '.3f'),
            ('period jitter p99 ms', 'period_jitter_p99_ms', '.3f'),
            ('period jitter max ms', 'period_jitter_max_ms', '.2f'),
            ('sensor->actuator p50 ms', 'sensor_to_actuator_p50_ms', '.3f'),
            ('sensor->actuator p99 ms', 'sensor_to_actuator_p99_ms', '.3f'),
            ('sensor->actuator max ms', 'sensor_to_actuator_max_ms', '.2f'),
            ('missed periods', 'missed_periods', 'd'),
            ('missed %', 'missed_pct', '.3f'),
            ('graph CPU % of one core', 'cpu_pct_of_one_core', '.1f')]
    print(f'  {"":26s}' + ''.join(f'{"realtime " + r["mode"]:>14s}' for r in runs)
          + f'{"target":>10s}')
    for label, key, fmt in rows:
        target = TARGETS.get(key)
        print(f'  {label:26s}' + ''.join(f'{format(r[key], fmt):>14s}' for r in runs)
              + (f'{"<= " + format(target, "g"):>10s}' if target is not None else ''))
    for r in runs:
        worst = sorted(r['overruns'].items(), key=lambda kv: -float(kv[1]['worst_late_ms']))
        print(f'  realtime {r["mode"]}: nodes\' own counts (missed/late/worst ms): ' + ', '.join(
            f'{n} {v["missed_periods"]}/{v["late_periods"]}/{float(v["worst_late_ms"]):.1f}'
            for n, v in worst[:4]))
        print(f'  realtime {r["mode"]}: hypervisor steal during the run: ' + ', '.join(
            f'{c} {v} ms' for c, v in sorted(r['steal_ms_per_cpu'].items())))
        print(f'  realtime {r["mode"]}: page faults during the run (minor/major): ' + ', '.join(
            f'{k} {v[0]}/{v[1]}' for k, v in sorted(r['page_faults_per_node'].items())))
        print(f'  realtime {r["mode"]}: CPU per node, % of one core (main thread % / wake-ups '
              f'per s, DDS threads % / wake-ups per s):')
        for name, pct in sorted(r['cpu_pct_per_node'].items(), key=lambda kv: -kv[1]):
            kinds = r['threads_per_node'].get(name, {})
            main, dds = kinds.get('main', (0, 0)), kinds.get('dds', (0, 0))
            print(f'    {name:26s} {pct:5.1f}  (main {main[0]:.1f} / {main[1]}, '
                  f'DDS {dds[0]:.1f} / {dds[1]})')


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--duration', type=float, default=60.0, help='real-time run, s (default 60)')
    p.add_argument('--load', type=int, default=0, metavar='N',
                   help='busy-loop processes at normal priority during the real-time runs')
    p.add_argument('--realtime', choices=('on', 'off', 'both'), default='both',
                   help='real-time scheduling of the ring in the real-time runs (default both)')
    last_cpu = str(max(os.sched_getaffinity(0)))
    p.add_argument('--cpu-affinity', default=last_cpu if len(os.sched_getaffinity(0)) > 1
                   else '', metavar='LIST',
                   help=f'CPUs of the ring (default {last_cpu}, the last one; \'\' = anywhere)')
    p.add_argument('--controller', default='ff_pid')
    p.add_argument('--skip-realtime', action='store_true')
    p.add_argument('--skip-lockstep', action='store_true')
    p.add_argument('--json', action='store_true')
    _common.add_options(p)
    args = p.parse_args()
    if args.smoke:      # one short real-time run; lock-step's lap alone takes longer
        args.duration, args.realtime, args.skip_lockstep = 3.0, 'on', True
    out = {'load_average_before': os.getloadavg()}
    try:
        if not args.skip_realtime:
            modes = ('on', 'off') if args.realtime == 'both' else (args.realtime,)
            out['realtime'] = [realtime_run(args.duration, args.controller, m, args.load,
                                            args.cpu_affinity) for m in modes]
        if not args.skip_lockstep:
            out['lockstep_multi'] = lockstep(False, args.controller)
            out['lockstep_single'] = lockstep(True, args.controller)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    out['load_average_after'] = os.getloadavg()
    _common.save(args, 'bench_graph', out)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    if 'realtime' in out:
        r = out['realtime'][0]
        print(f'real time, {r["processes"]} processes, {r["controller"]} active, '
              f'{r["duration_s"]:g} s, --load {r["load"]}, ring on CPUs '
              f'{r["cpu_affinity"] or "any"}:')
        _table(out['realtime'])
    for key in ('lockstep_multi', 'lockstep_single'):
        if key in out:
            r = out[key]
            print(f'lock-step {"single process" if r["single_process"] else "multi-process"}: '
                  f'{r["simulated_s"]:g} s lap in {r["run_s"]:.2f} s run ({r["rtf_run"]:.1f}x), '
                  f'{r["to_lap_end_s"]:.2f} s with start-up ({r["rtf_incl_startup"]:.1f}x), '
                  f'{r["wall_s"]:.2f} s with stop and metrics')
    print(f'load average before {out["load_average_before"][0]:.2f}, after '
          f'{out["load_average_after"][0]:.2f} ({os.cpu_count()} CPUs)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
