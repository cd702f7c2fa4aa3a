"""README's main command as a user runs it: the whole process, and the lock-step step inside it.

    .venv/bin/python bench/bench_command.py [--runs 3] [--json] [--record performance]

`thermal-mgmt run --controller ff_pid --lockstep --plot FILE` (three laps of the default lap,
one process, recorded, analysed, plotted), each run a fresh process after one warm-up run (the
numba and calibration caches warm, as on a user's second run): wall time from the start to the
exit, CPU of the process and its children, and the command's own report (`--json`: start-up,
the laps, `command_s`); median and range over `--runs`. Then the lock-step step: CPU of every
thread per step of one lap in the same layout with the recorder (`bench_floor.graph_lap`).
"""
import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common
from bench_floor import graph_lap

COMMAND = ('run', '--controller', 'ff_pid', '--lockstep')


def _cpu_children_s():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def one_run(work, extra=()):
    """One whole command in a fresh process: wall, CPU and its own report."""
    bag, png = work / f'bag_{time.monotonic_ns()}', work / 'run.png'
    argv = _common.cli_command(*COMMAND, *extra, '--bag', bag, '--plot', png, '--json')
    cpu0, t0 = _cpu_children_s(), time.monotonic()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    wall, cpu = time.monotonic() - t0, _cpu_children_s() - cpu0
    if proc.returncode != 0:
        raise SystemExit(f'bench_command: the command failed ({proc.returncode}): '
                         f'{proc.stderr.strip().splitlines()[-1:]}')
    report = json.loads(proc.stdout)
    steps = report['run']['steps']
    return {'wall_s': wall, 'cpu_s': cpu, 'command_s': report['command_s'],
            'startup_s': report['startup_s'], 'laps_s': report['run_s'],
            'steps': steps, 'wall_us_per_step_in_laps': report['run_s'] / steps * 1e6,
            'real_time_factor': report['real_time_factor'], 'plotted': png.is_file()}


def _summary(runs, key):
    values = [r[key] for r in runs]
    return {'median': round(statistics.median(values), 3), 'min': round(min(values), 3),
            'max': round(max(values), 3)}


def measure(runs, extra=(), step_max=None):
    """Warm-up, then `runs` whole commands; then the step's CPU over a lap (`step_max` steps)."""
    with tempfile.TemporaryDirectory(prefix='bench_command_') as tmp:
        work = Path(tmp)
        one_run(work, extra)                       # warm-up: caches, page cache
        rows = [one_run(work, extra) for _ in range(runs)]
    lap = graph_lap('single', 'ff_pid', 1, max_steps=step_max)
    if not lap['ok']:
        raise SystemExit(f'bench_command: the lock-step lap failed: {lap["crashed"]}')
    return {
        'command': 'thermal-mgmt ' + ' '.join(COMMAND + tuple(extra)) + ' --plot FILE',
        'runs': runs,
        'whole_command_wall_s': _summary(rows, 'wall_s'),
        'whole_command_cpu_s': _summary(rows, 'cpu_s'),
        'reported_command_s': _summary(rows, 'command_s'),
        'startup_s': _summary(rows, 'startup_s'),
        'laps_s': _summary(rows, 'laps_s'),
        # the process's start and imports, the stop, the bag's analysis, the plot
        'outside_graph_s': _summary([dict(r, rest=r['wall_s'] - r['startup_s'] - r['laps_s'])
                                     for r in rows], 'rest'),
        'wall_us_per_step_in_laps': _summary(rows, 'wall_us_per_step_in_laps'),
        'steps': rows[0]['steps'],
        'plotted': all(r['plotted'] for r in rows),
        'lockstep_cpu_us_per_step_single_process_recorded':
            round(lap['cpu_us_per_step'], 1) if lap['cpu_us_per_step'] else None,
        'lockstep_real_time_factor_single_process_recorded':
            round(lap['rtf_run'], 1) if lap['rtf_run'] else None,
    }


def main():
    """Parse, measure, print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=3, help='measured runs after the warm-up')
    _common.add_options(ap)
    args = ap.parse_args()
    if args.runs < 1:
        ap.error('--runs: at least 1')
    extra = ()
    if args.smoke:
        # a 5 s lap once: every path, figures meaningless
        import numpy as np

        from thermal_mgmt.model.lap import Lap, write_lap
        lap = Path(tempfile.mkdtemp(prefix='bench_command_lap_')) / 'lap.csv'
        t = np.arange(0.0, 5.01, 0.5)
        write_lap(lap, Lap(t, 6000.0 + 300.0 * np.sin(t), t < 3.0), comment='smoke lap')
        extra, args.runs = ('--lap', str(lap), '--laps', '1'), 1
    try:
        report = measure(args.runs, extra, step_max=500 if args.smoke else None)
    finally:
        if extra:
            shutil.rmtree(Path(extra[1]).parent, ignore_errors=True)
    _common.save(args, 'bench_command', report)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    w = report['whole_command_wall_s']
    print(f'{report["command"]}: whole command {w["median"]} s wall (median of {args.runs}, '
          f'{w["min"]}-{w["max"]}), CPU {report["whole_command_cpu_s"]["median"]} s; start-up '
          f'{report["startup_s"]["median"]} s, laps {report["laps_s"]["median"]} s, the rest '
          f'{report["outside_graph_s"]["median"]} s; lock-step step '
          f'{report["lockstep_cpu_us_per_step_single_process_recorded"]} us CPU')


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(main())
