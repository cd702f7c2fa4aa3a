"""What `run` does after the bag closes: read a run bag, its metrics, its lap figure.

    .venv/bin/python bench/bench_bag_read.py BAG [--repeats 3]

Times, in turns in this process (the best of --repeats): every recorded message of the topics
the analysis reads, through the mcap reader and rclpy's deserialisation (`Bag.decoded`, the
way the analysis read a bag before) and as numpy columns (`Bag.columns`); `analysis.read_run`;
`analysis.run_metrics` + the lap figure as `run --plot` draws it. Then, in fresh processes, the
import of matplotlib and the plot module (what a first figure pays).
"""
import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from thermal_mgmt import analysis  # noqa: E402
from thermal_mgmt.bag import open_bag  # noqa: E402


def _topics(path):
    with open_bag(path) as bag:
        present = {t.name for t in bag.topics()}
    wanted = list(analysis.NEEDED) + [analysis.START_TOPIC, analysis.ACTIVE_TOPIC,
                                      '/engine/speed', '/engine/full_load',
                                      '/pump/flow_command', '/engine/water_temperature',
                                      '/pump/flow_stamp', '/controller_manager/switch_events']
    return [t for t in wanted if t in present]


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('bag', nargs='?', help='a run bag (--smoke: the shipped sample bag)')
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--smoke', action='store_true', help='the sample bag, one repeat (seconds)')
    args = p.parse_args()
    if args.smoke:
        args.bag = args.bag or str(Path(__file__).resolve().parents[1] / 'bags' / 'sample_lap')
        args.repeats = 1
    if not args.bag:
        p.error('a bag is needed (or --smoke)')
    names = _topics(args.bag)
    out = Path(tempfile.mkdtemp(prefix='bench_bag_read_')) / 'lap.png'

    def decoded():
        with open_bag(args.bag) as bag:
            return sum(1 for _ in bag.decoded(names, log_time_order=False))

    def columns():
        with open_bag(args.bag) as bag:
            return sum(len(c) for c in bag.columns(names).values())

    def metrics_and_plot():
        from thermal_mgmt.cli.bags import draw_bag_plot
        analysis.run_metrics(args.bag)
        draw_bag_plot(args.bag, str(out))

    variants = {'messages, mcap reader + rclpy': decoded, 'messages, numpy columns': columns,
                'analysis.read_run': lambda: analysis.read_run(args.bag),
                'run_metrics + lap figure (as run --plot)': metrics_and_plot}
    best = {}
    counts = {}
    for _ in range(args.repeats):
        for name, run in variants.items():
            t0 = time.perf_counter()
            counts[name] = run()
            best[name] = min(best.get(name, float('inf')), time.perf_counter() - t0)
    n = counts['messages, numpy columns']
    print(f'{args.bag}: {n} messages of {len(names)} topics')
    for name, seconds in best.items():
        print(f'  {name:42s} {seconds:8.3f} s')
    code = ('import time; t = time.perf_counter(); import thermal_mgmt.plots.lap; '
            'print(time.perf_counter() - t)')
    imports = [float(subprocess.run([sys.executable, '-c', code], capture_output=True,
                                    text=True, check=True).stdout) for _ in range(args.repeats)]
    print(f'  {"import of the plot module (fresh process)":42s} {min(imports):8.3f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
