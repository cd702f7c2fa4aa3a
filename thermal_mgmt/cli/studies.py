"""`thermal-mgmt sweep` and `thermal-mgmt montecarlo`: the offline studies of the paper.

Both take the model options of `cli.common.add_model_options`; `montecarlo` reads --kp/--ki/--kd
as sampling ranges A:B instead of gain overrides.
"""
import json
import os
import sys
import time

from thermal_mgmt.atomic import atomic_directory, atomic_write_text
from thermal_mgmt.cli import common, detailed
from thermal_mgmt.cli.output import csv_text, print_json, progress
from thermal_mgmt.control.strategies import PID_STRATEGIES
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.metrics import METRIC_KEYS
from thermal_mgmt.plots.workers import FigureWorkers
from thermal_mgmt.studies import anticyclical, montecarlo, sweep

SWEEP_COLUMNS = (('target_k', 'target_coasting_k') + METRIC_KEYS
                 + ('min_boiling_margin_k', 'heat_saving_kw', 'heat_saving_share'))
#: options whose values may start with '-' (negative gain ranges such as `--kp -3:-0.5`)
NEGATIVE_VALUE_OPTIONS = tuple(f'--{gain}' for gain in montecarlo.GAINS)


# ----------------------------------------------------------------------------- sweep
def _sweep(args):
    from thermal_mgmt.model.validation import check_targets
    targets = sweep.parse_targets(args.targets)
    for target in (targets[0], targets[-1]):
        try:
            check_targets(target, target + args.target_coasting_offset, target)
        except UserError as exc:
            raise UserError(f'--targets {args.targets}: {exc}') from None
    stepped = detailed.wants_detailed(args)   # the 3D head or an FMU: a DetailedStudy
    study = detailed.study_of(args)
    pid_params = study.config.control.pid
    with progress(len(targets), 'sweep', unit='target') as bar:
        result = sweep.sweep(study, args.strategy, targets,
                             coasting_offset_k=args.target_coasting_offset,
                             std_limit_k=args.std_limit, pid_params=pid_params,
                             reference_max_k=args.reference_max, progress=bar.update,
                             run_facts=detailed.sweep_facts(study) if stepped else None)
    boiling = [r['target_k'] for r in result['rows'] if r.get('min_boiling_margin_k', 0) < 0]
    if boiling:
        print(f'thermal-mgmt: warning: the water exceeds its saturation temperature at '
              f'{study.config.engine.coolant_pressure_pa / 1e5:g} bar for {len(boiling)} '
              f'target(s) ({min(boiling):g}..{max(boiling):g} K; no boiling in the models, '
              'results there are not physical)', file=sys.stderr)
    if args.csv:   # a plant without a column (no water model: no boiling margin) leaves it empty
        atomic_write_text(args.csv, csv_text(SWEEP_COLUMNS, ([r.get(c, '') for c in SWEEP_COLUMNS]
                                                             for r in result['rows'])))
    if args.plot:
        from thermal_mgmt.plots.studies import plot_sweep  # matplotlib: only when plotting
        plot_sweep(result, args.plot)
    result['plant'] = args.plant
    if stepped:
        result['command_position'] = study.plant.command_position
    result['config'] = {'dt_s': study.dt_s, 'laps': study.laps,
                        'lap': study.lap.source, 'config': study.config.source,
                        'kp_kg_k_s': pid_params.kp_kg_k_s, 'ki_kg_k_s2': pid_params.ki_kg_k_s2,
                        'kd_kg_k': pid_params.kd_kg_k, 'anti_windup': pid_params.anti_windup,
                        **(detailed.sweep_config(study) if stepped else {})}
    if args.json:
        print_json(result)
        return 0
    on = f' on the {args.plant} plant (command position {study.plant.command_position})' \
        if stepped else ''
    print(f'sweep {args.strategy}{on}: {len(targets)} targets, dt {study.dt_s:g} s, '
          f'metrics over lap {study.laps} of {study.laps}')
    print(f'{"target K":>9} {"mean K":>8} {"std K":>7} {"min K":>8} {"max K":>8} '
          f'{"flow kg/s":>9} {"heat kW":>8} {"P_hyd W":>8} {"saving kW":>9}')
    for r in result['rows']:
        print(f'{r["target_k"]:9.2f} {r["mean_temperature_k"]:8.2f} '
              f'{r["std_temperature_k"]:7.3f} {r["min_temperature_k"]:8.2f} '
              f'{r["max_temperature_k"]:8.2f} {r["mean_flow_kg_s"]:9.3f} '
              f'{r["mean_heat_flow_kw"]:8.2f} {r["mean_hydraulic_power_w"]:8.1f} '
              f'{r["heat_saving_kw"]:9.2f}')
    ref = result['reference']
    feasible = result['feasible_range']
    print(f'mechanical reference (max {ref["max_temperature_k"]:g} K): std '
          f'{ref["std_temperature_k"]:.3f} K, mean {ref["mean_temperature_k"]:.2f} K, '
          f'heat {ref["mean_heat_flow_kw"]:.2f} kW')
    print(f'feasible mean-temperature range: {feasible["span_k"]:.2f} K '
          f'({feasible["low_k"]:.2f}..{feasible["high_k"]:.2f} K)')
    limited = result['std_limited_range']
    if limited:
        note = ('' if result['std_limited_contiguous']
                else ' (targets within the limit are not contiguous)')
        print(f'range with std <= {args.std_limit:g} K: {limited["span_k"]:.2f} K '
              f'({limited["low_k"]:.2f}..{limited["high_k"]:.2f} K, targets '
              f'{limited["target_low_k"]:g}..{limited["target_high_k"]:g} K){note}')
    else:
        print(f'range with std <= {args.std_limit:g} K: none of the targets')
    return 0


# ----------------------------------------------------------------------------- montecarlo
MC_FILES = ('samples.csv', 'best.csv', 'pareto.csv')
MC_RUN_FILE = 'montecarlo.json'  # the run's facts (strategy, targets, dt, laps, config, lap)


def _run_on_scheduler(args, simulator, gains, pid_params, progress):
    """The metrics table of `run_gain_sets`, one Dask task per chunk (same rows, same order)."""
    import numpy as np

    from thermal_mgmt import batch
    starts = range(0, len(gains), args.chunk)
    tasks = [batch.Task(montecarlo.run_gain_sets,
                        (simulator, args.strategy, gains[i:i + args.chunk], args.target,
                         args.target_coasting, pid_params), {'chunk': args.chunk})
             for i in starts]
    parts = batch.run_batch(tasks, scheduler=args.scheduler, progress=progress,
                            weights=[len(gains[i:i + args.chunk]) for i in starts])
    return np.concatenate(parts)


def _montecarlo(args):
    ranges = dict(montecarlo.DEFAULT_RANGES)
    for gain in montecarlo.GAINS:
        text = getattr(args, gain)
        if text is not None:
            ranges[gain] = montecarlo.parse_gain_range(text, gain)
    common.at_least('--samples', args.samples)
    common.at_least('--seed', args.seed, 0)
    common.at_least('--best', args.best)
    common.at_least('--chunk', args.chunk)
    # started before numba is imported: they load matplotlib while this process loads numba
    with FigureWorkers() as workers:
        return _run_montecarlo(args, ranges, workers)


def _run_montecarlo(args, ranges, workers):
    from thermal_mgmt.model.simulate import PERIODIC_TOLERANCE_K
    simulator = detailed.study_of(args, gains=False)
    if detailed.wants_detailed(args):   # the 3D head or an FMU: one run per set
        args.chunk = 1
    pid_params = simulator.config.control.pid
    simulator.check_targets(args.target, args.target_coasting)  # before the long run
    gains = montecarlo.sample_gains(args.samples, args.seed, ranges, args.sampler)
    started = time.perf_counter()
    with progress(len(gains), 'montecarlo') as bar:
        if args.scheduler:
            table = _run_on_scheduler(args, simulator, gains, pid_params, bar.update)
        else:
            table = montecarlo.run_gain_sets(simulator, args.strategy, gains, args.target,
                                          args.target_coasting, pid_params, chunk=args.chunk,
                                          progress=bar.update)
    elapsed = time.perf_counter() - started
    by_std, by_score, score = montecarlo.best_sets(table, args.target, args.best)
    front = montecarlo.pareto_front(montecarlo.column(table, 'std_temperature_k'),
                                 montecarlo.column(table, 'mean_hydraulic_power_w'))
    columns = ('index',) + montecarlo.GAIN_COLUMNS + montecarlo.MC_KEYS + ('periodic', 'score')
    periodic = montecarlo.column(table, 'lap_change_k') <= PERIODIC_TOLERANCE_K

    # Python floats once for all rows: indexing numpy per value took a sixth of the CSV time.
    gain_rows, table_rows, score_list = gains.tolist(), table.tolist(), score.tolist()
    periodic_text = ['true' if p else 'false' for p in periodic.tolist()]

    def rows(indices):
        for i in indices:
            yield [str(int(i))] + gain_rows[i] + table_rows[i] + [periodic_text[i], score_list[i]]

    def write(directory):
        def put(name, text):
            with open(os.path.join(directory, name), 'w', encoding='utf-8', newline='') as stream:
                stream.write(text)
        workers.send([('plot_montecarlo', (gains, table, montecarlo.MC_KEYS, ranges, args.target,
                                           front, directory, k, n))
                      for k, n in workers.shares()])
        put('samples.csv', csv_text(columns, rows(range(len(gains)))))
        ranked = [[ranking, str(rank)] + row
                  for ranking, order in (('std', by_std), ('score', by_score))
                  for rank, row in enumerate(rows(order), start=1)]
        put('best.csv', csv_text(('ranking', 'rank') + columns, ranked))
        put('pareto.csv', csv_text(columns, rows(front)))
        put(MC_RUN_FILE, json.dumps(run_facts, indent=2) + '\n')
        drawn = sorted(pair for share in workers.results() for pair in share)
        return list(MC_FILES) + [MC_RUN_FILE] + [name for _, name in drawn]

    # What `twostage --from DIR` needs to re-run these sets on the same case.
    run_facts = {'strategy': args.strategy, 'target_k': args.target,
                 'target_coasting_k': (args.target if args.target_coasting is None
                                       else args.target_coasting),
                 'dt_s': simulator.dt_s, 'laps': simulator.laps,
                 'config': simulator.config.source, 'lap': simulator.lap.source,
                 'anti_windup': pid_params.anti_windup, 'samples': int(len(gains)),
                 'seed': args.seed, 'sampler': args.sampler}
    names = atomic_directory(args.out, write)

    def describe(i):
        return {'index': int(i), **dict(zip(montecarlo.GAIN_COLUMNS, map(float, gains[i]))),
                **dict(zip(montecarlo.MC_KEYS, map(float, table[i]))),
                'periodic': bool(periodic[i]), 'score': float(score[i])}
    summary = {
        'samples': int(len(gains)), 'seed': args.seed, 'sampler': args.sampler,
        'strategy': args.strategy, 'target_k': args.target,
        'target_coasting_k': args.target if args.target_coasting is None else args.target_coasting,
        'ranges': {g: list(ranges[g]) for g in montecarlo.GAINS},
        'dt_s': simulator.dt_s, 'laps': simulator.laps, 'elapsed_s': elapsed,
        'scheduler': args.scheduler,
        'score': 'n(std_temperature_k) + n(|mean_temperature_k - target|) + '
                 'n(mean_hydraulic_power_w), n = min-max normalisation over the samples; '
                 'lower is better',
        'out': os.path.abspath(args.out), 'files': names,
        'best_by_std': describe(by_std[0]), 'best_by_score': describe(by_score[0]),
        'pareto_size': int(len(front)),
        'periodic_sets': int(periodic.sum()),
    }
    if args.json:
        print_json(summary)
        return 0
    print(f'montecarlo {args.strategy}: {len(gains)} sets ({args.sampler}, seed {args.seed}), '
          f'target {args.target:g} K, dt {simulator.dt_s:g} s, {simulator.laps} laps: '
          f'{elapsed:.2f} s')
    units = montecarlo.GAIN_UNITS
    print('ranges: ' + ', '.join(f'{g} {ranges[g][0]:g}..{ranges[g][1]:g} {units[g]}'
                                 for g in montecarlo.GAINS))
    column = montecarlo.column
    for label, i in (('best by std', by_std[0]), ('best by score', by_score[0])):
        print(f'{label}: kp {gains[i, 0]:.3f} ki {gains[i, 1]:.4f} kd {gains[i, 2]:.3f} -> std '
              f'{column(table, "std_temperature_k")[i]:.3f} K, mean '
              f'{column(table, "mean_temperature_k")[i]:.2f} K, P_hyd '
              f'{column(table, "mean_hydraulic_power_w")[i]:.1f} W, score {score[i]:.3f}')
    print(f'Pareto front (std vs mean hydraulic power): {len(front)} sets')
    if simulator.laps > 1:
        print(f'periodic (lap-to-lap change <= {PERIODIC_TOLERANCE_K:g} K): '
              f'{int(periodic.sum())} of {len(gains)} sets')
    else:
        print('one lap: periodicity not checked (use --laps >= 2)')
    print(f'wrote {os.path.abspath(args.out)}: {", ".join(names)}')
    return 0


# ----------------------------------------------------------------------------- study anticyclical
DEFAULT_PAIRS = ('385:400', '395:415', '407:427')


def _anticyclical(args):
    pairs = [anticyclical.parse_pair(text) for text in (args.pair or DEFAULT_PAIRS)]
    simulator = common.make_simulator(args)
    with progress(len(pairs), 'anticyclical') as bar:
        result = anticyclical.anticyclical_study(simulator, args.strategy, pairs,
                                            pid_params=simulator.config.control.pid,
                                            progress=bar.update)
    if args.plot:
        from thermal_mgmt.plots.studies import plot_anticyclical
        plot_anticyclical(result, args.plot)
    if args.csv:
        columns = ('target_k', 'target_coasting_k', 'constant_target_k', 'mean_temperature_k',
                   'anticyclical_std_k', 'constant_std_k', 'std_difference_k',
                   'anticyclical_hydraulic_w', 'constant_hydraulic_w')
        atomic_write_text(args.csv, csv_text(columns, ([
            r['target_k'], r['target_coasting_k'], r['constant_target_k'],
            r['anticyclical']['mean_temperature_k'], r['anticyclical']['std_temperature_k'],
            r['constant']['std_temperature_k'], r['std_difference_k'],
            r['anticyclical']['mean_hydraulic_power_w'], r['constant']['mean_hydraulic_power_w']]
            for r in result['rows'])))
    if args.json:
        print_json(result)
        return 0
    print(f'anticyclical vs constant target at equal lap mean ({args.strategy}, anti-windup '
          f'{simulator.config.control.pid.anti_windup}):')
    print(f'{"targets K":>12} {"lap mean K":>10} {"std anti K":>10} {"const K":>8} '
          f'{"std const K":>11} {"smoother":>9}')
    for r in result['rows']:
        print(f'{r["target_k"]:>5g}/{r["target_coasting_k"]:<6g} '
              f'{r["anticyclical"]["mean_temperature_k"]:10.2f} '
              f'{r["anticyclical"]["std_temperature_k"]:10.3f} {r["constant_target_k"]:8.2f} '
              f'{r["constant"]["std_temperature_k"]:11.3f} '
              f'{"anti" if r["std_difference_k"] < 0 else "constant":>9}')
    return 0


def register(subparsers):
    """Add `sweep`, `montecarlo` and `study anticyclical`."""
    sweep_parser = subparsers.add_parser(
        'sweep', help='sweep the target: feasible temperature range and spread per target',
        description='Run one strategy over a range of targets (one row per target, the metrics '
                    'schema plus the heat saving against the mechanical pump calibrated to '
                    '--reference-max). Reports the feasible mean-temperature range (max - min of '
                    'the lap mean over the targets) and the range over the targets whose lap std '
                    'stays within --std-limit.')
    sweep_parser.add_argument('--targets', required=True, metavar='START:STOP:STEP',
                       help='targets in K, STOP included when on the grid, e.g. 380:470:5')
    sweep_parser.add_argument('--target-coasting-offset', type=float, default=0.0, metavar='K',
                       help='coasting target = target + K (anticyclical; default 0)')
    sweep_parser.add_argument('--std-limit', type=float, default=6.0, metavar='K',
                       help='std limit for the second range (default 6 K)')
    sweep_parser.add_argument('--reference-max', type=common.temperature_option, metavar='K',
                       help='lap maximum of the mechanical reference (default: config, 407 K)')
    sweep_parser.add_argument('--csv', metavar='FILE', help='write the rows as CSV')
    sweep_parser.add_argument('--plot', metavar='PNG', help='write the feasible-range figure')
    common.add_model_options(sweep_parser)
    detailed.add_plant_options(sweep_parser)
    sweep_parser.set_defaults(func=_sweep)

    mc = subparsers.add_parser(
        'montecarlo',
        help='Monte Carlo over the PID gains (kP, kI, kD): CSV, heat maps, best sets',
        description='Sample (kP, kI, kD) space-filling in a box (scrambled Sobol seeded by '
                    '--seed, '
                    'or a seeded Latin hypercube), simulate every set (compiled, parallel, '
                    'chunked), and write DIR/samples.csv (every set), DIR/best.csv (the best '
                    'sets by std and by the combined score), DIR/pareto.csv (Pareto front of '
                    'std_temperature_k vs mean_hydraulic_power_w), five heat maps (kP-kI and '
                    'kP-kD, coloured by temperature std and by mean hydraulic power; kP-kI by '
                    'the hydraulic power std; samples binned to a grid, binned mean) and '
                    'pareto.png. Combined score = '
                    'n(std) + n(|mean - target|) + n(mean hydraulic power), n = min-max '
                    'normalisation over the samples, lower is better. Everything is written to '
                    'a temp directory first and moved into place.')
    for gain in montecarlo.GAINS:
        low, high = montecarlo.DEFAULT_RANGES[gain]
        mc.add_argument(f'--{gain}', metavar='A:B',
                        help=f'range of {gain} in {montecarlo.GAIN_UNITS[gain]}, A < B <= 0 '
                             f'(default {low:g}:{high:g})')
    mc.add_argument('--samples', type=int, required=True, metavar='N')
    mc.add_argument('--seed', type=int, default=0, metavar='S', help='sampler seed (default 0)')
    mc.add_argument('--sampler', choices=montecarlo.SAMPLERS, default='sobol')
    mc.add_argument('--target', type=float, required=True, metavar='K')
    mc.add_argument('--target-coasting', type=float, metavar='K',
                    help='coasting target (default: the target)')
    mc.add_argument('--strategy', choices=PID_STRATEGIES, default=PID_STRATEGIES[0])
    mc.add_argument('--out', required=True, metavar='DIR')
    mc.add_argument('--best', type=int, default=10, metavar='N',
                    help='sets per ranking in best.csv')
    mc.add_argument('--chunk', type=int, default=2048, metavar='N',
                    help='sets per compiled call (bounds memory; default 2048)')
    mc.add_argument('--scheduler', metavar='ADDRESS',
                    help='run the chunks on the Dask cluster of this scheduler (e.g. '
                         'tcp://host:8786; its workers need thermal_mgmt installed); default: '
                         'in this process')
    common.add_model_options(mc, strategy=False, gains=False)
    detailed.add_plant_options(mc)
    mc.set_defaults(func=_montecarlo)

    study = subparsers.add_parser('study', help="studies of the paper's claims",
                                  description="Studies that test the paper's claims.")
    kinds = study.add_subparsers(dest='study', required=True, metavar='STUDY')
    anti = kinds.add_parser(
        'anticyclical', help='anticyclical targets vs a constant target of equal lap mean',
        description='For each --pair FULL:COASTING run the anticyclical targets, find the '
                    'constant target with the same lap mean, and compare the lap std (the '
                    'paper: a higher coasting target smooths the temperature).')
    anti.add_argument('--pair', action='append', metavar='FULL:COASTING',
                      help=f'targets in K (repeatable; default {" ".join(DEFAULT_PAIRS)})')
    anti.add_argument('--csv', metavar='FILE', help='write the rows as CSV')
    anti.add_argument('--plot', metavar='PNG', help='std against lap mean, both kinds')
    common.add_model_options(anti)
    anti.set_defaults(func=_anticyclical)
