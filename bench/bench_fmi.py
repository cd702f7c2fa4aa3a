"""What the FMI and export paths cost: the exported FMU as the plant against the native plant, and
`bag export` per message.

The plant: one default lap (11400 steps) of FF + PID through `PlantLoop`, on the native lumped
plant and on the exported FMU through fmpy (`--plant fmu:`), in turns (the machine is shared:
alternation spreads a change of load over both); the median per-step times and their ratio, in
wall and process (CPU) time. The FMU's step is four calls through ctypes into pythonfmu's binary,
which calls the slave's Python code, so its floor is that overhead, not the physics.

The export: the shipped sample bag to each format, messages per second of CPU time.

    .venv/bin/python bench/bench_fmi.py [--rounds 3]
"""
import argparse
import statistics
import tempfile
import time
from pathlib import Path

from thermal_mgmt import paths
from thermal_mgmt.bag.export import export_bag
from thermal_mgmt.fmi.export import build_fmu
from thermal_mgmt.model.factory import make_plant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant_loop import PlantLoop

ROOT = Path(__file__).resolve().parents[1]


def lap_run(config, lap, kind):
    """(wall s, CPU s, steps) of one FF + PID lap from the plant's start."""
    plant = make_plant(config, kind)
    plant.start(lap)
    loop = PlantLoop(config, lap, plant)
    wall, cpu = time.perf_counter(), time.process_time()
    run = loop.run('ff_pid', laps=1)
    return time.perf_counter() - wall, time.process_time() - cpu, run.series['temperature_k'].size


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--smoke', action='store_true', help='one round (seconds)')
    args = parser.parse_args()
    if args.smoke:
        args.rounds = 1
    config = load_config(paths.default_config_path())
    lap = load_lap(paths.default_lap_path())
    with tempfile.TemporaryDirectory() as temp:
        fmu = Path(temp) / 'plant.fmu'
        build_fmu(config, lap, fmu)
        kinds = {'native': 'lumped', 'fmu': f'fmu:{fmu}'}
        times = {name: [] for name in kinds}
        for _ in range(args.rounds):
            for name, kind in kinds.items():
                times[name].append(lap_run(config, lap, kind))
        steps = times['native'][0][2]
        median = {name: (statistics.median(t[0] for t in runs) / steps * 1e6,
                         statistics.median(t[1] for t in runs) / steps * 1e6)
                  for name, runs in times.items()}
        for name, (wall, cpu) in median.items():
            print(f'{name:>6} plant: {wall:8.1f} us/step wall, {cpu:8.1f} us/step CPU '
                  f'({steps} steps, median of {args.rounds})')
        print(f'FMU / native: {median["fmu"][0] / median["native"][0]:.1f}x wall, '
              f'{median["fmu"][1] / median["native"][1]:.1f}x CPU')
        bag = ROOT / 'bags' / 'sample_lap'
        for fmt, suffix in (('csv', '.csv'), ('mdf4', '.mf4'), ('parquet', '.parquet')):
            cpu = time.process_time()
            summary = export_bag(bag, Path(temp) / f'lap{suffix}', fmt)
            cpu = time.process_time() - cpu
            print(f'bag export {fmt:>7}: {summary["messages"]} messages in {cpu:.2f} s CPU, '
                  f'{summary["messages"] / cpu:,.0f} messages/s')


if __name__ == '__main__':
    main()
