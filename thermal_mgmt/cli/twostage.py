"""`thermal-mgmt twostage`: best Monte Carlo sets and the paper's strategies on both plants.

thermal_mgmt.studies.two_stage does the study, thermal_mgmt.plots.twostage draws; this module
parses, runs the batch and writes.
"""
import json
import os
import time

import numpy as np

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.plant_kinds import DETAILED, LUMPED

OUT_FILES = ('twostage.json', 'runs.csv', 'positions.csv', 'regions.csv')


def register(subparsers):
    """Add `twostage`."""
    from thermal_mgmt.cli.common import temperature_option
    from thermal_mgmt.studies.two_stage import DEFAULT_COASTING_OFFSET_K, FEASIBLE_TOLERANCE_K
    p = subparsers.add_parser(
        'twostage', help='best Monte Carlo sets and the paper\'s strategies on both plants',
        description='Stage two of the paper: run the best gain sets of a lumped Monte Carlo '
                    '(ranked by its combined score) and the paper\'s strategies (feedforward, '
                    'pid, ff_pid with the config\'s gains, anticyclical = ff_pid with the '
                    'coasting target raised by --coasting-offset) at every target on the lumped '
                    'plant and on --plant, each against the mechanical pump calibrated to '
                    '--reference-max on its own plant. Runs go through a Dask cluster (local '
                    'worker processes, or --scheduler). Writes DIR/twostage.json (rows, '
                    'references, per plant and case: feasible range, highest feasible target, '
                    'heat saving there, std figures), runs.csv, positions.csv, regions.csv, '
                    'feasible_range.png, std_vs_target.png, heat_saving.png, '
                    'saving_by_region.png and positions.png (the featured case: the best Monte '
                    'Carlo set, else ff_pid, at its highest feasible target), and field.png (a '
                    'plant with a temperature field: the section through a cylinder at '
                    f'--field-time of the same run). A target is '
                    f'feasible when the lap mean is within {FEASIBLE_TOLERANCE_K:g} K of the '
                    'lap mean of the target.')
    p.add_argument('--from', dest='from_dir', required=True, metavar='MC_DIR',
                   help='the --out directory of a lumped `montecarlo` run')
    p.add_argument('--top', type=int, default=3, metavar='N',
                   help='best sets by combined score to validate (default 3; 0: none)')
    p.add_argument('--targets', default='380:500:20', metavar='START:STOP:STEP',
                   help='full-load targets in K (default 380:500:20)')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--plant', default=DETAILED, metavar='KIND',
                   help='the second-stage plant: detailed (default) or package.module:factory '
                        '(your own plant, docs/detailed_model.md)')
    p.add_argument('--coasting-offset', type=float, default=DEFAULT_COASTING_OFFSET_K,
                   metavar='K', help='anticyclical: coasting target = target + K '
                                     f'(default {DEFAULT_COASTING_OFFSET_K:g})')
    p.add_argument('--reference-max', type=temperature_option, metavar='K',
                   help='lap maximum of the mechanical reference (default: config, 407 K)')
    p.add_argument('--field-time', type=float, metavar='S',
                   help='time in the lap of field.png, the temperature section of the featured '
                        'run (default: the peak full-load speed)')
    p.add_argument('--field-cylinder', type=int, default=1, metavar='N',
                   help='cylinder of the section, 1-based (default 1)')
    p.add_argument('--config', metavar='FILE',
                   help="model params-file (default: the Monte Carlo's, else the shipped one)")
    p.add_argument('--lap', metavar='FILE',
                   help="lap CSV (default: the Monte Carlo's, else the shipped one)")
    p.add_argument('--dt', type=float, metavar='S', help="step in s (default: the Monte Carlo's)")
    p.add_argument('--laps', type=int, metavar='N',
                   help='laps per run, metrics from the last (default: config simulation.laps)')
    p.add_argument('--workers', type=int, metavar='N',
                   help='worker processes of the local cluster (default: one per core)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run on the Dask cluster of this scheduler instead (e.g. '
                        'tcp://host:8786; its workers need thermal_mgmt installed)')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=cmd_twostage)


def _inputs(args, facts):
    from thermal_mgmt import paths
    from thermal_mgmt.model.lap import load_lap
    from thermal_mgmt.model.params import load_config

    def pick(option, given, recorded, default):
        if given:
            path = given
        elif recorded and os.path.isfile(recorded):
            path = recorded
        else:
            path = default
        if not os.path.isfile(path):
            raise UserError(f'{option} {path}: no such file')
        return path
    config = load_config(pick('--config', args.config, facts.get('config'),
                              paths.default_config_path()))
    if facts.get('anti_windup'):
        config = config.with_pid(anti_windup=facts['anti_windup'])
    lap = load_lap(pick('--lap', args.lap, facts.get('lap'), paths.default_lap_path()))
    return config, lap


def build_study(args):
    """(Study, Monte Carlo facts) from the options; every check before the long run."""
    from thermal_mgmt.model.factory import make_plant
    from thermal_mgmt.model.lap import steps_per_lap
    from thermal_mgmt.studies import sweep, two_stage
    if args.top < 0:
        raise UserError(f'--top {args.top}: must be >= 0')
    if args.workers is not None and args.workers < 1:
        raise UserError(f'--workers {args.workers}: must be >= 1')
    targets = two_stage.check_targets(sweep.parse_targets(args.targets))
    facts, mc_cases = two_stage.read_montecarlo(args.from_dir, args.top)
    config, lap = _inputs(args, facts)
    dt_s = float(args.dt if args.dt is not None else facts.get('dt_s') or config.control.period_s)
    if not 0 < dt_s <= 1.0:
        raise UserError(f'--dt {dt_s}: the step must be in (0, 1] s')
    steps_per_lap(lap, dt_s)
    laps = config.laps if args.laps is None else args.laps
    if laps < 1:
        raise UserError(f'--laps {laps}: at least 1 lap')
    if args.plant == LUMPED:
        raise UserError('--plant lumped: stage two needs another plant (detailed, or '
                        'package.module:factory)')
    plants = (LUMPED, args.plant)
    for kind in plants:
        plant = make_plant(config, kind)   # a bad kind or plant config fails here, in one line
    if args.field_cylinder < 1:
        raise UserError(f'--field-cylinder {args.field_cylinder}: must be >= 1')
    if two_stage.has_field(plant):
        try:
            plant.section(args.field_cylinder)
        except ValueError as exc:
            raise UserError(f'--field-cylinder {args.field_cylinder}: {exc}') from None
    cases = tuple(mc_cases + two_stage.paper_cases(args.coasting_offset))
    for target in (targets[0], targets[-1]):
        if not 250.0 < target + args.coasting_offset < 1000.0:
            raise UserError(f'--coasting-offset {args.coasting_offset}: coasting target '
                            f'{target + args.coasting_offset} K outside (250, 1000) K')
    reference_max = args.reference_max or config.control.reference_max_temperature_k
    featured = mc_cases[0].label if mc_cases else 'ff_pid'
    speed, full = lap.steps(dt_s)
    field_time = args.field_time
    if field_time is None:
        field_time = float(np.argmax(np.where(full, speed, 0.0)) * dt_s)
    if not 0 <= field_time < lap.duration_s:
        raise UserError(f'--field-time {field_time}: must be in [0, {lap.duration_s:g}) s '
                        '(a time in the lap)')
    return two_stage.Study(config, lap, plants, cases, targets, dt_s, laps, reference_max,
                           featured, field_time, args.field_cylinder), facts


def cmd_twostage(args):
    """Run `twostage`."""
    from thermal_mgmt import batch
    from thermal_mgmt.cli.output import progress
    from thermal_mgmt.studies import two_stage
    study, facts = build_study(args)
    tasks, keys = two_stage.tasks(study)
    started = time.perf_counter()
    with batch.Cluster(args.workers, args.scheduler) as cluster, \
            progress(len(tasks), 'twostage', unit='run') as bar:
        results = cluster.run(tasks, progress=bar.update)
    elapsed = time.perf_counter() - started
    document, series = two_stage.collect(study, keys, results)
    document.update(elapsed_s=elapsed, montecarlo={'from': os.path.abspath(args.from_dir),
                                                   **facts},
                    cases=[{'label': c.label, 'strategy': c.strategy,
                            'gains': list(c.gains) if c.gains else None,
                            'coasting_offset_k': c.coasting_offset_k} for c in study.cases])
    names = _write(args.out, study, document, series)
    document['out'], document['files'] = os.path.abspath(args.out), names
    if args.json:
        print(json.dumps({k: v for k, v in document.items() if k != 'rows'}, indent=2))
        return 0
    _print_summary(study, document, elapsed)
    return 0


def _write(out, study, document, series):
    from thermal_mgmt.atomic import atomic_directory
    from thermal_mgmt.cli.output import csv_text
    from thermal_mgmt.plots import twostage as plots
    from thermal_mgmt.studies import two_stage
    validation = study.plants[-1]
    featured_target = two_stage.featured_target(document, validation)

    def cell(value):
        if value is None:
            return ''
        return value if isinstance(value, str) else str(value) if isinstance(value, bool) \
            else float(value)

    def write(directory):
        def put(name, text):
            with open(os.path.join(directory, name), 'w', encoding='utf-8', newline='') as f:
                f.write(text)
        put('twostage.json', json.dumps(document, indent=2) + '\n')
        put('runs.csv', csv_text(two_stage.ROW_COLUMNS,
                                 ([cell(r[c]) for c in two_stage.ROW_COLUMNS]
                                  for r in document['rows'])))
        put('positions.csv', csv_text(('plant', 'case', 'target_k', 'position',
                                       'mean_temperature_k', 'std_temperature_k',
                                       'min_temperature_k', 'max_temperature_k'),
                                      two_stage.position_rows(document['rows'])))
        put('regions.csv', csv_text(('plant', 'case', 'target_k', 'region', 'heat_flow_kw',
                                     'heat_saving_kw'), two_stage.region_rows(document['rows'])))
        names = list(OUT_FILES) + plots.plot_study(document, directory)
        savings = {}
        for plant in study.plants:
            target = two_stage.featured_target(document, plant)
            row = next(r for r in document['rows'] if r['plant'] == plant
                       and r['case'] == study.featured and r['target_k'] == target)
            savings[f'{plant} at {target:g} K'] = row['heat_saving_by_region_kw']
        plots.plot_region_saving(os.path.join(directory, plots.REGION_PNG), savings,
                                 title=f'{study.featured}: heat saved by region at the highest '
                                       'feasible target, against mechanical')
        names.append(plots.REGION_PNG)
        run = series[(validation, featured_target)]
        plots.plot_positions(os.path.join(directory, plots.POSITIONS_PNG), run['time_s'],
                             run['position_names'], run['positions_k'],
                             document['references'][validation]['command_position'],
                             full_load=run['full_load'], target_k=run['target_k'],
                             title=f'{validation} plant, {study.featured}, target '
                                   f'{featured_target:g} K: every position over the last lap')
        names.append(plots.POSITIONS_PNG)
        cut = run.get('section')
        if cut is not None:
            plots.plot_section(os.path.join(directory, plots.FIELD_PNG), cut['y_edges_m'],
                               cut['z_edges_m'], cut['field_k'], ('y, across (exhaust > 0)',
                                                                 'z, up from the deck'),
                               title=f'{validation} plant, {study.featured} at '
                                     f'{featured_target:g} K: section through cylinder '
                                     f'{cut["cylinder"]} at t = {cut["time_s"]:.2f} s of the '
                                     'lap', marks=cut['marks'])
            names.append(plots.FIELD_PNG)
        return names
    return atomic_directory(out, write)


def _print_summary(study, document, elapsed):
    print(f'twostage: {len(study.cases)} cases x {len(study.targets)} targets on '
          f'{" and ".join(study.plants)}, {study.laps} laps each, dt {study.dt_s:g} s: '
          f'{elapsed:.1f} s')
    for plant in study.plants:
        ref = document['references'][plant]
        print(f'{plant}: mechanical max {ref["max_temperature_k"]:g} K, std '
              f'{ref["std_temperature_k"]:.2f} K, {ref["mean_heat_flow_kw"]:.2f} kW to water')
        print(f'  {"case":<13}{"range K":>8}{"top K":>8}{"saving kW":>10}{"best std K":>11}'
              f'{"at K":>7}')
        for case in study.cases:
            s = document['summary'][plant][case.label]
            top = s['highest_feasible_target_k']
            saving = s['heat_saving_at_highest_feasible_kw']
            print(f'  {case.label:<13}{s["feasible_range_k"]:8.1f}'
                  f'{top if top is not None else float("nan"):8.0f}'
                  f'{saving if saving is not None else float("nan"):10.2f}'
                  f'{s["best_std_k"]:11.2f}{s["best_std_target_k"]:7.0f}')
    print(f'wrote {document["out"]}: {", ".join(document["files"])}')
