"""Orphans: how long the nodes outlive a SIGKILLed launcher (target: every node gone within 3 s).

    .venv/bin/python bench/bench_orphans.py [--trials 100] [--max-delay 6]

Each trial starts `thermal-mgmt run` (real time, two candidates, the recorder on), SIGKILLs the
launcher a random delay in [0, --max-delay] s after its first node process appeared (so trials
hit every phase of the nodes: imports, middleware start-up, discovery, running), and measures
the time from the kill until no process of its tree (collected every 20 ms until the kill) is
left, zombies counted as gone. Prints every trial's figure and the worst; exits 1 if a trial
exceeds 3 s.
"""
import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from conftest import alive, cli_command, descendants, write_test_lap  # noqa: E402

TARGET_S = 3.0


def trial(lap, tmp, delay_s):
    """Seconds from the launcher's SIGKILL until its whole tree is gone."""
    proc = subprocess.Popen(cli_command('run', '--controller', 'mechanical', '--laps', 1,
                                        '--lap', lap, '--bag', tmp / f'bag_{time.monotonic_ns()}',
                                        '--candidates', 'mechanical,pid'),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    tree = set()
    while not tree and proc.poll() is None:       # until the first node process is there
        tree.update(descendants(proc.pid))
        time.sleep(0.02)
    end = time.monotonic() + delay_s
    while time.monotonic() < end:
        tree.update(descendants(proc.pid))
        time.sleep(0.02)
    tree.update(descendants(proc.pid))
    proc.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    proc.wait()
    while any(alive(p) for p in tree):
        if time.monotonic() - t_kill > 30.0:
            for p in tree:
                if alive(p):
                    os.kill(p, signal.SIGKILL)
            return float('inf'), len(tree)
        time.sleep(0.01)
    return time.monotonic() - t_kill, len(tree)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--trials', type=int, default=100)
    p.add_argument('--max-delay', type=float, default=8.0,
                   help='latest kill, s after the first node process appeared (default 8)')
    p.add_argument('--seed', type=int, default=1)
    args = p.parse_args()
    try:   # measure on time: above the machine's other load, below every node of the graph
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(10))
    except OSError:
        pass
    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix='bench_orphans_'))
    lap = write_test_lap(tmp / 'lap.csv', duration_s=60.0)
    times = []
    try:
        for i in range(args.trials):
            delay = rng.uniform(0.0, args.max_delay)
            seconds, n = trial(lap, tmp, delay)
            times.append(seconds)
            print(f'trial {i + 1:3d}: killed {delay:4.1f} s after the first node, {n:2d} '
                  f'processes, all gone after {seconds:.3f} s', flush=True)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
    if not times:
        return 130
    times.sort()
    print(f'{len(times)} trials: worst {times[-1]:.3f} s, median {times[len(times) // 2]:.3f} s '
          f'(target <= {TARGET_S:g} s); load average {os.getloadavg()[0]:.1f} (2 cores, shared '
          f'machine)')
    return 0 if times[-1] <= TARGET_S else 1


if __name__ == '__main__':
    sys.exit(main())
