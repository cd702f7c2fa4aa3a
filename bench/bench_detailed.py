"""Benchmark of the detailed plant: step times (full model and ROM), lap time, ROM error, dt, mesh.

    .venv/bin/python bench/bench_detailed.py                 # step and lap times
    .venv/bin/python bench/bench_detailed.py --compare       # + ROM vs full model over a lap
    .venv/bin/python bench/bench_detailed.py --dt            # + dt 10 -> 5 ms, PID loop (ROM)
    .venv/bin/python bench/bench_detailed.py --mesh          # + mesh refined by 2 (ROM; minutes)
    .venv/bin/python bench/bench_detailed.py --mesh-full     # refined by 2, full model (CG) laps
    .venv/bin/python bench/bench_detailed.py --mesh-steady   # refined by 2, steady states only
    .venv/bin/python bench/bench_detailed.py --paper         # the section-4 figures only
    .venv/bin/python bench/bench_detailed.py --rank          # + ROM step vs the bulk-film basis
    .venv/bin/python bench/bench_detailed.py --cli           # only: one-lap `simulate` CPU s

The machine is shared: compare figures as ratios within one run.
"""

import argparse
import os
import resource
import subprocess
import tempfile
import time
from pathlib import Path

import _common
import numpy as np

from thermal_mgmt.model.detailed.plant import DetailedPlant
from thermal_mgmt.model.detailed.study import DetailedStudy
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.paths import default_config_path, default_lap_path
from thermal_mgmt.studies.paper_figures import paper_figures

RATIO_KG_S_RPM = 2.0 / 8000.0  # an open-loop mechanical pump: the same flows for both models


def step_times(plant, lap, steps, dt_s=0.01):
    """Per-step wall times (ms) over the first `steps` steps of the lap, mechanical flow."""
    speed, full = lap.steps(dt_s)
    plant.reset(420.0)
    times = np.empty(steps)
    for k in range(steps):
        i = k % speed.size
        start = time.perf_counter()
        plant.step(RATIO_KG_S_RPM * speed[i], speed[i], bool(full[i]), dt_s)
        times[k] = time.perf_counter() - start
    return times[20:] * 1e3


def lap_run(config, lap, plant, dt_s=0.01):
    """One lap of PID from 420 K: (wall s, PlantRun)."""
    plant.reset(420.0)
    loop = PlantLoop(config, lap, plant, dt_s)
    start, cpu = time.perf_counter(), time.process_time()
    run = loop.run('pid', target_k=430.0, laps=1)
    return time.perf_counter() - start, time.process_time() - cpu, run


def open_loop(config, lap, plant, dt_s=0.01):
    """One lap of the fixed mechanical ratio from 420 K (positions x samples)."""
    plant.reset(420.0)
    return PlantLoop(config, lap, plant, dt_s).run('mechanical', ratio=RATIO_KG_S_RPM, laps=1)


def _largest_change(names, a, b):
    """'lap means change <= x K, std <= y K' over every position of two PlantRuns."""
    change = {
        key: max(abs(a.positions[n][key] - b.positions[n][key]) for n in names)
        for key in ('mean_temperature_k', 'std_temperature_k')
    }
    return (
        f'lap means change <= {change["mean_temperature_k"]:.4f} K, '
        f'std <= {change["std_temperature_k"]:.4f} K'
    )


def replay(plant, lap, flows_kg_s, dt_s=0.01):
    """Positions (x steps) of the plant from its start (`Plant.start`) on a flow series."""
    speed, full = lap.steps(dt_s)
    plant.start(lap)
    out = np.empty((len(plant.position_names), flows_kg_s.size))
    for k, flow in enumerate(flows_kg_s):
        out[:, k] = plant.position_temperatures_k()
        plant.step(flow, speed[k], bool(full[k]), dt_s)
    return out


def mesh_refinement(config, lap, plant):
    """Every position's lap mean and std on the default and the 2x refined mesh, same flows.

    The closed loop's lap std is ill-conditioned (docs/detailed_model.md, "dt with the PID"), so
    both meshes get the same flows from their own start: the open-loop mechanical pump, and the
    PID's flows of one lap (430 K) recorded on the default mesh. Both meshes run `plant`'s engine.
    """
    start = time.perf_counter()
    engine = plant.params.solver['engine']
    fine = DetailedPlant(config, engine=engine, mesh_refine=2)
    rank = (f', ROM rank {fine.model.rank} (default {plant.model.rank})'
            if engine == 'rom' else '')
    print(
        f'refined mesh ({engine}): {fine.system.cells} cells (default {plant.system.cells})'
        f'{rank}, ready in {time.perf_counter() - start:.0f} s'
    )
    plant.start(lap)
    pid = PlantLoop(config, lap, plant).run('pid', target_k=430.0, laps=1)
    flows = {
        'mechanical': RATIO_KG_S_RPM * lap.steps(0.01)[0],
        'PID 430 K flows': pid.series['flow_kg_s'],
    }
    for name, flow in flows.items():
        start = time.perf_counter()
        coarse, refined = (replay(p, lap, flow) for p in (plant, fine))
        print(f'{name}: both meshes in {time.perf_counter() - start:.0f} s')
        if name != 'mechanical':
            assert np.abs(coarse - pid.position_series_k).max() < 1e-9, 'replay is the loop'
        print(f'{name} (lap from Plant.start): position  mean default -> refined, std')
        for n, a, b in zip(plant.position_names, coarse, refined):
            print(
                f'  {n:<16} mean {a.mean():.2f} -> {b.mean():.2f} K ({b.mean() - a.mean():+.2f}), '
                f'std {a.std():.3f} -> {b.std():.3f} K ({b.std() - a.std():+.3f})'
            )
        d_mean = np.abs(refined.mean(axis=1) - coarse.mean(axis=1))
        d_std = np.abs(refined.std(axis=1) - coarse.std(axis=1))
        print(f'  largest change: mean {d_mean.max():.2f} K, std {d_std.max():.3f} K')


def mesh_steady(config, lap):
    """Every position's steady state (lap-mean boundary, full model, direct solve) on the default
    and the 2x refined mesh at three flows: the mesh error without a ROM build (about a minute).
    """
    speed, full = lap.steps(config.control.period_s)   # the start's sampling (`Plant.start`)
    flows = (0.25, 1.3, 4.5)
    steady = []
    for factor in (1, 2):
        plant = DetailedPlant(config, engine='full', mesh_refine=factor)
        rows = []
        for flow in flows:
            plant.steady_start(flow, speed, full)
            rows.append(plant.position_temperatures_k())
        steady.append(np.array(rows))
        print(f'refine {factor}: {plant.system.cells} cells')
    print('steady state: position  default K (change on refining) at ' +
          ', '.join(f'{f} kg/s' for f in flows))
    for i, n in enumerate(plant.position_names):
        print(f'  {n:<16} ' + '  '.join(
            f'{steady[0][k, i]:.2f} ({steady[1][k, i] - steady[0][k, i]:+.2f})'
            for k in range(len(flows))))
    print(f'  largest change: {np.abs(steady[1] - steady[0]).max():.2f} K')


def rank_comparison(config, lap, rom, steps, rounds=5):
    """Step times of this basis against the bulk-film basis at rom_tolerance 3e-4, in turns.

    The other basis is built here without the cache (its sampling is not this code's: an entry
    of it would sit under this code's key).
    """
    from thermal_mgmt.model.detailed import rom_basis as rom_module

    film = rom_module.FILM_ITERATIONS
    try:
        rom_module.FILM_ITERATIONS = 0   # the snapshots' conductances at the bulk's film
        other = DetailedPlant(config, detailed=rom.params.with_values(
            {('solver', 'rom_tolerance'): 3e-4}), rom_cache=False)
    finally:
        rom_module.FILM_ITERATIONS = film
    medians = {'this': [], 'other': []}
    for _ in range(rounds):
        for name, plant in (('this', rom), ('other', other)):
            medians[name].append(np.median(step_times(plant, lap, steps // rounds + 20)))
    this, before = np.median(medians['this']), np.median(medians['other'])
    print(f'ROM rank {rom.model.rank} (bulk film, 3e-4: {other.model.rank}): step median '
          f'{this:.3f} ms vs {before:.3f} ms, ratio {this / before:.2f} '
          f'(in turns, {rounds} rounds)')


def cli_runs(lap_path=None):
    """One lap of `simulate --plant detailed --strategy pid`, cold then warm cache: wall, CPU."""
    command = _common.cli_command('simulate', '--plant', 'detailed', '--strategy', 'pid',
                                  '--laps', '1', '--json')
    if lap_path is not None:
        command += ['--lap', str(lap_path)]
    with tempfile.TemporaryDirectory(prefix='bench_detailed_cache_') as cache:
        env = dict(os.environ, XDG_CACHE_HOME=cache)
        for name in ('cold cache (ROM build + reference)', 'warm cache'):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            print(f'`thermal-mgmt simulate --plant detailed --strategy pid --laps 1`, {name}: '
                  f'{wall:.1f} s wall, {cpu:.1f} s CPU')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=2000, help='steps timed per model')
    parser.add_argument('--compare', action='store_true', help='ROM vs full model over a lap')
    parser.add_argument('--dt', action='store_true', help='dt 10 ms vs 5 ms on the ROM')
    parser.add_argument('--mesh', action='store_true', help='mesh refined by 2 (ROM)')
    parser.add_argument('--mesh-full', action='store_true',
                        help='mesh refined by 2: laps of the full model (CG) on both meshes')
    parser.add_argument('--mesh-steady', action='store_true',
                        help='mesh refined by 2: steady states only (full model)')
    parser.add_argument('--paper', action='store_true', help="the paper's section-4 figures only")
    parser.add_argument('--rank', action='store_true',
                        help='ROM step: this basis vs the bulk-film basis at rom_tolerance 3e-4')
    parser.add_argument('--cli', action='store_true',
                        help='only: one lap of `simulate --plant detailed`, cold and warm cache')
    _common.add_options(parser, figures=False)
    args = parser.parse_args()
    config, lap = load_config(default_config_path()), load_lap(default_lap_path())
    lap_path = None
    if args.smoke:     # the default path on a 5 s lap, 40 steps timed (the first 20 untimed)
        args.steps = 40
        lap_path = _common.write_lap(Path(tempfile.mkdtemp(prefix='bench_detailed_'))
                                     / 'lap.csv', duration_s=5.0)
        lap = load_lap(lap_path)
    if args.mesh_steady:
        mesh_steady(config, lap)
        return
    if args.mesh_full:
        mesh_refinement(config, lap, DetailedPlant(config, engine='full'))
        return
    if args.cli:
        cli_runs(lap_path)
        return
    if args.paper:
        start = time.perf_counter()
        figures = paper_figures(config, lap, DetailedPlant(config))
        for key, value in figures.items():
            print(f'{key}: {value}')
        print(f'computed in {time.perf_counter() - start:.1f} s')
        return
    start = time.perf_counter()
    rom = DetailedPlant(config, engine='rom')
    print(
        f'cells {rom.system.cells}, ROM rank {rom.model.rank}, plant ready in '
        f'{time.perf_counter() - start:.1f} s (ROM from cache if built before)'
    )
    full = DetailedPlant(config, engine='full')
    for name, plant in (('full', full), ('rom', rom)):
        t = step_times(plant, lap, args.steps)
        extra = f', CG iterations last {plant.model.iterations}' if name == 'full' else ''
        print(
            f'{name:>4} step: median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms, '
            f'max {t.max():.3f} ms{extra}'
        )
    wall, cpu, run = lap_run(config, lap, rom)
    print(
        f'one {lap.duration_s:.0f} s lap offline (ROM, PID loop): {wall:.2f} s wall, '
        f'{cpu:.2f} s CPU; '
        f'Indy 1 mean {run.metrics["mean_temperature_k"]:.2f} K'
    )
    if args.compare:
        wall_full, cpu_full, _ = lap_run(config, lap, full)
        print(f'one lap offline (full model, PID loop): {wall_full:.2f} s wall, '
              f'{cpu_full:.2f} s CPU')
        rom.start(lap)
        # 420 K: the PID's flows jump between the pump's limits (at 430 K it holds the minimum)
        pid = PlantLoop(config, lap, rom).run('pid', target_k=420.0, laps=1)
        pairs = {
            'fixed ratio, from 420 K': (
                open_loop(config, lap, rom).position_series_k,
                open_loop(config, lap, full).position_series_k,
            ),
            'PID 420 K flows replayed, from Plant.start': tuple(
                replay(p, lap, pid.series['flow_kg_s']) for p in (rom, full)
            ),
        }
        for name, (a, b) in pairs.items():
            err = np.abs(a - b).max(axis=1)
            mean_err = np.abs(a.mean(axis=1) - b.mean(axis=1))
            std_err = np.abs(a.std(axis=1) - b.std(axis=1))
            print(
                f'ROM vs full over a lap ({name}): max |dT| {err.max():.3f} K '
                f'({rom.position_names[int(err.argmax())]}), lap means {mean_err.max():.3f} K, '
                f'std {std_err.max():.3f} K'
            )
    if args.dt:
        study = {dt: DetailedStudy(config, lap, rom, dt_s=dt) for dt in (0.01, 0.005)}
        runs = {dt: s.run('pid', target_k=430.0) for dt, s in study.items()}
        print(
            f'dt 10 -> 5 ms, controller and plant (PID 430 K, Plant.start + 1 lap): '
            f'{_largest_change(rom.position_names, runs[0.01], runs[0.005])}'
        )
        reference = study[0.01]
        rom.start(lap)
        flow, start = config.initial_flow_kg_s, rom.get_state()
        nudged = (start[0] + rom.model.reset(1e-3),) + tuple(start[1:])
        base, moved = (
            reference.loop.run('pid', target_k=430.0, laps=2, flow_kg_s=flow, state=state)
            for state in (start, nudged)
        )
        print(
            f'the same loop at 10 ms from its start + 1 mK (conditioning of the lap statistics): '
            f'{_largest_change(rom.position_names, base, moved)}'
        )
    if args.rank:
        rank_comparison(config, lap, rom, args.steps)
    if args.mesh:
        mesh_refinement(config, lap, rom)


if __name__ == '__main__':
    main()
