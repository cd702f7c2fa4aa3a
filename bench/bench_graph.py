"""Benchmark of the node graph: real-time quality at 10 ms, lock-step speed.

    .venv/bin/python bench/bench_graph.py [--duration 60] [--skip-realtime] [--skip-lockstep]
                                                [--controller ff_pid] [--json]

1. Real time (`--rate 1`), one process per node, all five candidates, the recorder on, for
   --duration seconds of the default lap: plant period jitter |period - 10 ms| (p50/p99/max,
   from the plant's own steady-clock ticks), sensor-to-actuator latency (T_k received -> the
   pump's answer m_{k+1} received, both by a probe node in the launcher process, so the two
   extra hops cancel; p50/p99/max), missed periods (steps whose pump answer was not in before the
   next tick, plus ticks more than half a period late), CPU of all node processes (utime+stime
   over the run, % of one core).
2. Lock-step real-time factor over one default lap (114 s), multi-process and --single-process:
   the run alone, and from the call to the lap's last step (planning and start-up included; the
   stop and the metrics from the bag after it are reported apart).

See bench/bench_floor.py for what bare rclpy rings reach on the same machine.
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from thermal_mgmt.graph.launcher import RunOptions, run_graph  # noqa: E402


def _cpu_ticks(pids, per=None):
    total = 0
    for pid in pids:
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])   # utime, stime
        if per is not None:
            per[pid] = int(fields[11]) + int(fields[12])
    return total


class Probe:
    """T_k and m_{k+1} receive times, in the launcher's executor."""

    def __init__(self, run):
        from sensor_msgs.msg import Temperature
        from std_msgs.msg import Float64

        from thermal_mgmt import topics
        from thermal_mgmt.nodes import common
        self.t_temp, self.t_flow = [], []
        mon = run.monitor
        mon.create_subscription(Temperature, topics.HEAD_TEMPERATURE,
                                lambda m: self.t_temp.append(time.monotonic_ns()), common.DATA_QOS)
        mon.create_subscription(Float64, topics.PUMP_FLOW,
                                lambda m: self.t_flow.append(time.monotonic_ns()), common.DATA_QOS)

    def latencies_ms(self):
        temp, flow = np.asarray(self.t_temp), np.asarray(self.t_flow)
        if temp.size < 10 or flow.size < 10:
            return np.array([])
        idx = np.searchsorted(flow, temp, side='left')
        ok = idx < flow.size
        lat = (flow[idx[ok]] - temp[ok]) / 1e6
        return lat[lat < 1000.0]


def realtime(duration_s, controller):
    state = {}

    def started(run):
        state['probe'] = Probe(run)
        state['names'] = {pid: name for name, pid in run.processes.pids().items()}
        state['pids'] = list(state['names'])
        state['per0'], state['per1'] = {}, {}
        state['cpu0'] = _cpu_ticks(state['pids'], state['per0'])
        state['t0'] = time.monotonic()

    def finished(run):
        state['cpu1'] = _cpu_ticks(state['pids'], state['per1'])
        state['t1'] = time.monotonic()

    bag = Path(tempfile.mkdtemp(prefix='bench_graph_')) / 'realtime'
    steps = int(round(duration_s / 0.01))
    result = run_graph(RunOptions(controller=controller, rate=1.0, laps=1000, max_steps=steps,
                                  bag_dir=str(bag), on_started=started, on_finished=finished))
    plant = result.stats.get('engine_plant', {}).get('values', {})
    hz = os.sysconf('SC_CLK_TCK')
    cpu_pct = 100.0 * (state['cpu1'] - state['cpu0']) / hz / (state['t1'] - state['t0'])
    lat = state['probe'].latencies_ms()
    periods = int(plant.get('periods', steps))
    missed = int(plant.get('stale_flow_steps', 0)) + int(plant.get('late_steps', 0))
    return {
        'duration_s': duration_s, 'steps': steps, 'controller': controller,
        'processes': len(state['pids']), 'ok': result.ok, 'crashed': result.crashed,
        'jitter_ms': {k: float(plant[f'jitter_{k}_ms']) for k in ('p50', 'p99', 'max')
                      if f'jitter_{k}_ms' in plant},
        'latency_ms': ({'p50': float(np.percentile(lat, 50)), 'p99': float(np.percentile(lat, 99)),
                        'max': float(lat.max()), 'samples': int(lat.size)} if lat.size else {}),
        'missed_periods': missed, 'stale_flow_steps': int(plant.get('stale_flow_steps', 0)),
        'late_steps': int(plant.get('late_steps', 0)),
        'missed_pct': 100.0 * missed / max(periods, 1),
        'cpu_pct_of_one_core': cpu_pct, 'bag': str(bag),
        'cpu_pct_per_node': {state['names'][pid]: round(100.0 * (state['per1'].get(pid, 0) - t0)
                                                        / hz / (state['t1'] - state['t0']), 1)
                             for pid, t0 in state['per0'].items()},
    }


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


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--duration', type=float, default=60.0, help='real-time run, s (default 60)')
    p.add_argument('--controller', default='ff_pid')
    p.add_argument('--skip-realtime', action='store_true')
    p.add_argument('--skip-lockstep', action='store_true')
    p.add_argument('--json', action='store_true')
    args = p.parse_args()
    out = {'load_average_before': os.getloadavg()}
    if not args.skip_realtime:
        out['realtime'] = realtime(args.duration, args.controller)
    if not args.skip_lockstep:
        out['lockstep_multi'] = lockstep(False, args.controller)
        out['lockstep_single'] = lockstep(True, args.controller)
    out['load_average_after'] = os.getloadavg()
    if args.json:
        print(json.dumps(out, indent=2))
        return
    if 'realtime' in out:
        r = out['realtime']
        j, lat = r['jitter_ms'], r['latency_ms']
        print(f'real time, {r["processes"]} processes, {r["controller"]} active, {r["duration_s"]:g} s:')
        print(f'  plant period jitter  p50 {j.get("p50", 0):.3f}  p99 {j.get("p99", 0):.3f}  '
              f'max {j.get("max", 0):.2f} ms   (target p99 <= 0.5 ms)')
        if lat:
            print(f'  sensor->actuator     p50 {lat["p50"]:.3f}  p99 {lat["p99"]:.3f}  '
                  f'max {lat["max"]:.2f} ms   (target p99 <= 2.5 ms)')
        print(f'  missed periods       {r["missed_periods"]} of {r["steps"]} ({r["missed_pct"]:.3f} %; '
              f'{r["stale_flow_steps"]} late answers, {r["late_steps"]} late ticks; target <= 0.1 %)')
        print(f'  CPU of the graph     {r["cpu_pct_of_one_core"]:.1f} % of one core (target < 40 %): '
              + ', '.join(f'{k} {v}' for k, v in sorted(r['cpu_pct_per_node'].items(),
                                                         key=lambda kv: -kv[1])))
    for key in ('lockstep_multi', 'lockstep_single'):
        if key in out:
            r = out[key]
            print(f'lock-step {"single process" if r["single_process"] else "multi-process"}: '
                  f'{r["simulated_s"]:g} s lap in {r["run_s"]:.2f} s run ({r["rtf_run"]:.1f}x), '
                  f'{r["to_lap_end_s"]:.2f} s with start-up ({r["rtf_incl_startup"]:.1f}x), '
                  f'{r["wall_s"]:.2f} s with stop and metrics')
    print(f'load average before {out["load_average_before"][0]:.2f}, after '
          f'{out["load_average_after"][0]:.2f} (2 cores, shared machine)')


if __name__ == '__main__':
    main()
