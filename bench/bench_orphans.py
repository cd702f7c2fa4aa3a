"""Orphans: how long the nodes outlive a SIGKILLed launcher (target: every node gone within 3 s).

    .venv/bin/python bench/bench_orphans.py [--trials 100] [--max-delay 6] [--smoke]

Each trial starts `thermal-mgmt run` (real time, two candidates, the recorder on), SIGKILLs the
launcher a random delay in [0, --max-delay] s after its first node process appeared (so trials
hit every phase of the nodes: imports, middleware start-up, discovery, running), and measures
the time from the kill until no process of its tree (collected right before the kill) is
left, zombies counted as gone. Prints every trial's figure (with when the launcher's reaper
ended: it ends once the group is gone, or when it SIGKILLs the group after its grace; and the
process that went last), then the worst, p99 and median; exits 1 if a trial exceeds 3 s.
"""
import argparse
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import add_options, alive, cli_command, descendants, write_lap

from thermal_mgmt.graph import supervisor

TARGET_S = 3.0


def _name(pid):
    """A tree member's short name: the node module, `reaper`, or the program."""
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace').split('\0')
    except OSError:
        return '?'
    if supervisor.REAPER_CODE in argv:
        return 'reaper'
    if '-m' in argv[:-1]:
        return argv[argv.index('-m') + 1].rsplit('.', 1)[-1]
    return Path(argv[0]).name


def _collect(tree, pid):
    for child in descendants(pid):   # read again: a child is named by its parent until exec
        tree[child] = _name(child)


def trial(lap, tmp, delay_s):
    """(s from the launcher's SIGKILL until its tree is gone, {name: s until it was gone})."""
    proc = subprocess.Popen(cli_command('run', '--controller', 'mechanical', '--laps', 1,
                                        '--lap', lap, '--bag', tmp / f'bag_{time.monotonic_ns()}',
                                        '--candidates', 'mechanical,pid'),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    tree = {}
    try:
        while not tree and proc.poll() is None:       # until the first node process is there
            _collect(tree, proc.pid)
            time.sleep(0.02)
        time.sleep(delay_s)   # no scan meanwhile: the bench's own load stays off the graph
        _collect(tree, proc.pid)
    finally:
        proc.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    proc.wait()
    gone = {-1: ('launcher', time.monotonic() - t_kill)}   # its exit ends with closing its files
    while len(gone) < len(tree) + 1:
        now = time.monotonic() - t_kill
        for pid, name in tree.items():
            if pid not in gone and not alive(pid):
                gone[pid] = (name, now)
        if now > 30.0:
            for pid in tree:
                if pid not in gone:
                    os.kill(pid, signal.SIGKILL)
                    gone[pid] = (tree[pid], float('inf'))
        time.sleep(0.01)
    return max(t for _, t in gone.values()), dict(gone.values())


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--trials', type=int, default=100)
    p.add_argument('--max-delay', type=float, default=8.0,
                   help='latest kill, s after the first node process appeared (default 8)')
    p.add_argument('--seed', type=int, default=1)
    add_options(p, figures=False)
    args = p.parse_args()
    if args.smoke:
        args.trials, args.max_delay = 1, 1.0
    try:   # measure on time: above the machine's other load, below every node of the graph
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(10))
    except OSError:
        pass
    signal.signal(signal.SIGTERM, signal.default_int_handler)   # stop: the running trial's too
    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix='bench_orphans_'))
    lap = write_lap(tmp / 'lap.csv', duration_s=60.0)
    times, killed = [], 0
    try:
        for i in range(args.trials):
            delay = rng.uniform(0.0, args.max_delay)
            seconds, gone = trial(lap, tmp, delay)
            times.append(seconds)
            reaper = gone.get('reaper')
            killed += reaper is not None and reaper - gone['launcher'] >= supervisor.GRACE_S
            late = ', '.join(f'{n} {t:.3f}' for n, t in sorted(gone.items(), key=lambda kv: kv[1])
                             if reaper is not None and t > reaper)
            print(f'trial {i + 1:3d}: killed {delay:4.1f} s after the first node, '
                  f'{len(gone) - 1:2d} processes, all gone after {seconds:.3f} s (last '
                  f'{max(gone, key=gone.get)}); launcher gone at {gone["launcher"]:.3f} s, reaper '
                  f'ended at {"-" if reaper is None else format(reaper, ".3f")} s'
                  + (f', gone after it: {late}' if late else ''), flush=True)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
    if not times:
        return 130
    times.sort()
    p99 = times[math.ceil(0.99 * len(times)) - 1]   # nearest rank
    print(f'{len(times)} trials: worst {times[-1]:.3f} s, p99 {p99:.3f} s, median '
          f'{times[len(times) // 2]:.3f} s (target <= {TARGET_S:g} s), '
          f'{sum(t > TARGET_S for t in times)} over; the reaper SIGKILLed the group in {killed}; '
          f'load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)')
    return 0 if args.smoke or times[-1] <= TARGET_S else 1   # smoke: figures mean nothing


if __name__ == '__main__':
    sys.exit(main())
