"""Benchmark of `thermal-mgmt test`: the shipped scenario set, wall time and CPU.

    .venv/bin/python bench/bench_hil.py [--jobs 2] [--json] [SCENARIO...]

Runs the scenarios (default: config/scenarios/*.yaml) once with `--jobs`, as a user would, and
prints: the wall time of the whole command, the CPU time of it and all its processes (user +
system of the reaped children), both per scenario, and the CPU time of a plain lock-step
`thermal-mgmt run` of the same lap and controller (the graph run alone) for the ratio of what
the test machinery adds. On a shared machine compare CPU seconds rather than wall time.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _timed(argv):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.run(argv, cwd=REPO, capture_output=True, text=True)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return proc, wall, cpu


def main():
    """Run and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('scenarios', nargs='*')
    p.add_argument('--jobs', type=int, default=2)
    p.add_argument('--json', action='store_true')
    p.add_argument('--smoke', action='store_true', help='one shipped scenario (seconds)')
    args = p.parse_args()
    if args.smoke and not args.scenarios:
        args.scenarios = sorted(str(f) for f in (REPO / 'config' / 'scenarios').glob('*.yaml'))[:1]
    files = args.scenarios or sorted(str(f) for f in (REPO / 'config' / 'scenarios')
                                     .glob('*.yaml'))
    cli = [sys.executable, '-m', 'thermal_mgmt.cli']
    with tempfile.TemporaryDirectory() as tmp:
        proc, wall, cpu = _timed(cli + ['test', *files, '--jobs', str(args.jobs), '--out',
                                        os.path.join(tmp, 'bags'), '--report',
                                        os.path.join(tmp, 'r.html'), '--junit',
                                        os.path.join(tmp, 'r.xml'), '--json'])
        if proc.returncode not in (0, 1):
            sys.exit(f'thermal-mgmt test failed: {proc.stderr.strip().splitlines()[-1:]}')
        results = json.loads(proc.stdout)['scenarios']
        plain, plain_wall, plain_cpu = _timed(cli + [
            'run', '--controller', 'ff_pid', '--lockstep', '--laps', '1', '--lap',
            str(REPO / 'config' / 'scenarios' / 'sprint_lap.csv'), '--bag',
            os.path.join(tmp, 'plain'), '--quiet'])
    n = len(results)
    out = {'scenarios': n, 'jobs': args.jobs, 'wall_s': wall, 'cpu_s': cpu,
           'cpu_per_scenario_s': cpu / n, 'wall_per_scenario_s': [r['wall_s'] for r in results],
           'plain_run_cpu_s': plain_cpu, 'plain_run_wall_s': plain_wall,
           'cpu_ratio_test_to_plain_run': cpu / n / plain_cpu,
           'load_average': os.getloadavg()}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f'{n} scenarios, --jobs {args.jobs}: {wall:.1f} s wall, {cpu:.1f} s CPU '
          f'({cpu / n:.1f} s CPU per scenario)')
    print(f'plain lock-step run of the same lap: {plain_cpu:.1f} s CPU, {plain_wall:.1f} s wall; '
          f'a scenario costs x{cpu / n / plain_cpu:.2f} of it')
    print(f'load average: {" ".join(f"{x:.1f}" for x in os.getloadavg())}')


if __name__ == '__main__':
    main()
