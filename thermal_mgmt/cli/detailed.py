"""`--plant detailed` for simulate, sweep and montecarlo: the same commands on the 3D head.

With the detailed plant the metrics (docs/interfaces.md) describe the command position, the JSON
adds `positions`, `heat_flow_by_region_kw` and, against the mechanical reference,
`heat_saving_by_region_kw`. The mechanical reference is calibrated on the detailed plant itself
(its lap maximum at the command position = --reference-max). `simulate --csv` writes the lumped
columns plus every position's T_k, `--plot` adds a panel of every position, `--match-max` finds the
target (mechanical: the ratio) whose lap maximum at the command position is the given K.
"""

import json

import numpy as np

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.detailed.params import ENGINES
from thermal_mgmt.model.plant_kinds import BUILTIN_PLANTS as PLANTS
from thermal_mgmt.model.plant_kinds import DETAILED, FMU_PREFIX, LUMPED, PLANT_KINDS


def plant_kind(value):
    """The argparse type of --plant: lumped, detailed or fmu:FILE.fmu[:MAP.yaml]."""
    import argparse

    if value in PLANTS or (value.startswith(FMU_PREFIX) and len(value) > len(FMU_PREFIX)):
        return value
    raise argparse.ArgumentTypeError(
        f'invalid choice: {value!r} (choose from {", ".join(PLANT_KINDS)})'
    )


def add_plant_options(parser):
    """--plant, --detailed-config, --mesh-refine, --detailed-engine."""
    parser.add_argument(
        '--plant',
        type=plant_kind,
        default=LUMPED,
        metavar='{' + ','.join(PLANT_KINDS) + '}',
        help='engine plant (default lumped; detailed = the 3D head, docs/detailed_model.md; '
        'fmu:FILE.fmu = an FMI 2.0 co-simulation FMU, docs/fmi.md)',
    )
    parser.add_argument(
        '--detailed-config',
        metavar='FILE',
        default=None,
        help='detailed-plant params-file (default: config/detailed.yaml)',
    )
    parser.add_argument(
        '--mesh-refine',
        type=int,
        default=None,
        metavar='F',
        help='detailed plant: split every cell into F per direction (default: config)',
    )
    parser.add_argument(
        '--detailed-engine',
        choices=ENGINES,
        default=None,
        help='detailed plant: reduced model or full CG solve per step (default: config)',
    )


def _check_lumped(args):
    for option, value in (
        ('--detailed-config', args.detailed_config),
        ('--mesh-refine', args.mesh_refine),
        ('--detailed-engine', args.detailed_engine),
    ):
        if value is not None:
            raise UserError(f'{option}: only with --plant detailed')


def wants_detailed(args):
    """Whether the command runs on a stepped plant (detailed or an FMU), not the kernel.

    Checks the detailed-only options.
    """
    plant = getattr(args, 'plant', LUMPED)
    if plant == DETAILED:
        return True
    _check_lumped(args)
    return plant != LUMPED


def _is_detailed(study):
    return study.plant.kind == DETAILED


def _plant_facts(study):
    """The detailed plant's config, engine and mesh (payload keys); an FMU's file."""
    plant = study.plant
    if not _is_detailed(study):
        return {'fmu': plant.path}
    return {
        'detailed_config': plant.params.source,
        'engine': plant.params.solver['engine'],
        'mesh_refine': plant.params.mesh['refine'],
    }


def make_study(args, config, lap):
    """A DetailedStudy for the options (laps: warm-up laps + 1, default 2; progress bars)."""
    from thermal_mgmt.cli.output import progress
    from thermal_mgmt.model.detailed.study import DetailedStudy

    if args.plant == DETAILED:
        from thermal_mgmt.model.detailed.params import load_detailed
        from thermal_mgmt.model.detailed.plant import DetailedPlant, default_detailed_path

        params = load_detailed(args.detailed_config or default_detailed_path())
        plant = DetailedPlant(
            config, detailed=params, engine=args.detailed_engine, mesh_refine=args.mesh_refine
        )
    else:
        from thermal_mgmt.model.factory import make_plant

        plant = make_plant(config, args.plant)
    laps = 2 if args.laps is None else args.laps
    if laps < 1:
        raise UserError(f'--laps {laps}: at least 1 lap')
    return DetailedStudy(config, lap, plant, dt_s=args.dt, warmup_laps=laps - 1,
                         progress=progress)


def _reference(study, args):
    reference_max = args.reference_max or study.config.control.reference_max_temperature_k
    ratio = study.mechanical_ratio(reference_max)
    return ratio, study.run('mechanical', ratio=ratio)


def _reference_facts(study, ratio, reference):
    """The JSON of the mechanical reference (the calibration's laps: 0 when from the cache)."""
    return {
        'strategy': 'mechanical',
        'ratio_kg_s_rpm': ratio,
        'calibration_laps': study.calibration_laps,
        'metrics': reference.metrics,
    }


def simulate(args):
    """`simulate --plant detailed`."""
    from thermal_mgmt.cli.common import load_inputs
    from thermal_mgmt.cli.output import format_metrics, print_json
    from thermal_mgmt.model.detailed.study import detailed_payload
    from thermal_mgmt.model.metrics import PERIODIC_TOLERANCE_K

    if args.switch:
        raise UserError('--switch: lumped plant only (the handover runs on the compiled kernel)')
    config, lap = load_inputs(args)
    study = make_study(args, config, lap)
    reference_ratio, reference = _reference(study, args)
    reference_facts = _reference_facts(study, reference_ratio, reference)
    ratio = reference_ratio
    target = config.control.target_k if args.target is None else args.target
    offset = (target if args.target_coasting is None else args.target_coasting) - target
    if args.strategy == 'mechanical':
        if args.match_max is not None:
            ratio = study.mechanical_ratio(args.match_max, guess=ratio, option='--match-max')
            run = study.run('mechanical', ratio=ratio)
        else:
            run = reference
    else:
        if args.match_max is not None:
            target = study.target_for_max(args.strategy, args.match_max, offset_coasting_k=offset)
        run = study.run(args.strategy, target_k=target, target_coasting_k=target + offset)
    coasting = target + offset
    if args.csv:
        _write_csv(args.csv, study, run)
    if args.plot:
        _plot(args.plot, study, run, reference, args.strategy, target)
    payload = {
        'strategy': args.strategy,
        'plant': args.plant,
        'target_k': target,
        'target_coasting_k': coasting,
        **({'ratio_kg_s_rpm': ratio} if args.strategy == 'mechanical' else {}),
        'laps': study.laps,
        'lap_change_k': run.lap_change_k,
        'periodic': run.lap_change_k is not None and run.lap_change_k <= PERIODIC_TOLERANCE_K,
        'dt_s': study.dt_s,
        'anti_windup': config.control.pid.anti_windup,
        'lap': lap.source,
        **_plant_facts(study),
        **detailed_payload(study, run, reference),
        'reference': reference_facts,
    }
    if args.json:
        print_json(payload)
        return 0
    on = (f'the detailed plant ({study.plant.system.cells} cells, {payload["engine"]})'
          if _is_detailed(study) else f'the FMU {study.plant.path}')
    print(
        f'{args.strategy} on {on}, command position {study.plant.command_position}, '
        f'metrics of lap {study.laps} of {study.laps}, dt {study.dt_s} s'
    )
    print(
        format_metrics(payload['metrics'], [('heat_saving_share', payload['heat_saving_share'])])
    )
    if run.lap_change_k is None:
        print('periodic: not checked (one lap: nothing to compare; use --laps >= 2)')
    else:
        print(f'periodic: {"yes" if payload["periodic"] else "NO"} (temperature metrics changed '
              f'by {run.lap_change_k:.3g} K from lap {study.laps - 1} to lap {study.laps})')
    print(f'{"position":<16}{"mean K":>9}{"std K":>8}{"min K":>9}{"max K":>9}')
    for name, m in payload['positions'].items():
        print(
            f'{name:<16}{m["mean_temperature_k"]:9.2f}{m["std_temperature_k"]:8.3f}'
            f'{m["min_temperature_k"]:9.2f}{m["max_temperature_k"]:9.2f}'
        )
    print(f'{"region":<16}{"heat kW":>9}{"saving kW":>10}')
    for name, kw in payload['heat_flow_by_region_kw'].items():
        print(f'{name:<16}{kw:9.3f}{payload["heat_saving_by_region_kw"][name]:10.3f}')
    print(
        f'reference: mechanical pump {reference_ratio * 1000:.4f} kg/s per 1000 rpm, max '
        f'{reference.metrics["max_temperature_k"]:.1f} K at {study.plant.command_position}'
    )
    return 0


def csv_columns(position_names):
    """The lumped `simulate --csv` columns, then `<position>_temperature_k` for every position."""
    from thermal_mgmt.cli.output import CSV_COLUMNS

    return CSV_COLUMNS + tuple(f'{name}_temperature_k' for name in position_names)


def _write_csv(path, study, run):
    """The scored lap: the command position's series and T_k at every position, per step."""
    from thermal_mgmt.atomic import atomic_output

    series = dict(run.series, time_s=run.time_s)
    names = study.plant.position_names
    columns = csv_columns(names)
    data = [series[c] for c in columns[: -len(names)]] + list(run.position_series_k)
    with atomic_output(path) as tmp:
        np.savetxt(tmp, np.column_stack(data), delimiter=',', header=','.join(columns),
                   comments='', fmt='%.10g')


def _plot(path, study, run, reference, strategy, target):
    """The lap figure of `simulate --plot` with a panel of every position."""
    from thermal_mgmt.atomic import atomic_output
    from thermal_mgmt.plots.lap import plot_lap_series

    series = dict(run.series, positions_k=dict(zip(study.plant.position_names,
                                                   run.position_series_k)))
    title = strategy if strategy == 'mechanical' else f'{strategy}, target {target:.1f} K'
    with atomic_output(path) as tmp:
        plot_lap_series(tmp, run.time_s, series, reference=reference.series,
                        title=f'{study.plant.kind} plant, {title} (command position '
                              f'{study.plant.command_position})',
                        reference_label='mechanical, max '
                                        f'{reference.metrics["max_temperature_k"]:.0f} K')


def sweep(args, targets):
    """`sweep --plant detailed`: rows with positions and heat by region."""
    from thermal_mgmt.cli.common import load_inputs
    from thermal_mgmt.cli.output import progress
    from thermal_mgmt.model.detailed.study import detailed_payload
    from thermal_mgmt.studies import _range_of

    if args.csv or args.plot:
        raise UserError('--csv and --plot: not yet with --plant detailed')
    config, lap = load_inputs(args)
    study = make_study(args, config, lap)
    ratio, reference = _reference(study, args)
    rows = []
    with progress(len(targets), 'sweep detailed', unit='target') as bar:
        for target in targets:
            run = study.run(
                args.strategy,
                target_k=float(target),
                target_coasting_k=float(target) + args.target_coasting_offset,
            )
            payload = detailed_payload(study, run, reference)
            rows.append(
                {
                    'target_k': float(target),
                    'target_coasting_k': float(target) + args.target_coasting_offset,
                    **payload['metrics'],
                    'heat_saving_share': payload['heat_saving_share'],
                    'positions': payload['positions'],
                    'heat_flow_by_region_kw': payload['heat_flow_by_region_kw'],
                    'heat_saving_by_region_kw': payload['heat_saving_by_region_kw'],
                }
            )
            bar.update(1)
    within = [r for r in rows if r['std_temperature_k'] <= args.std_limit]
    result = {
        'strategy': args.strategy,
        'plant': args.plant,
        'command_position': study.plant.command_position,
        'rows': rows,
        'feasible_range': _range_of(rows),
        'std_limited_range': _range_of(within),
        'reference': {
            'strategy': 'mechanical',
            'ratio_kg_s_rpm': ratio,
            'max_temperature_k': reference.metrics['max_temperature_k'],
            **reference.metrics,
            'positions': reference.positions,
            'heat_flow_by_region_kw': study.region_heat_kw(reference),
        },
        'config': {
            'dt_s': study.dt_s,
            'laps': study.laps,
            'lap': lap.source,
            **{k: v for k, v in _plant_facts(study).items() if k in ('detailed_config', 'fmu')},
        },
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f'sweep {args.strategy} on the {args.plant} plant: {len(targets)} targets, command '
        'position '
        f'{study.plant.command_position}'
    )
    print(
        f'{"target K":>9} {"mean K":>8} {"std K":>7} {"max K":>8} {"heat kW":>8} {"saving kW":>9}'
    )
    for r in rows:
        print(
            f'{r["target_k"]:9.2f} {r["mean_temperature_k"]:8.2f} {r["std_temperature_k"]:7.3f} '
            f'{r["max_temperature_k"]:8.2f} {r["mean_heat_flow_kw"]:8.2f} '
            f'{r["heat_saving_kw"]:9.2f}'
        )
    f = result['feasible_range']
    print(
        f'feasible mean-temperature range: {f["span_k"]:.2f} K '
        f'({f["low_k"]:.2f}..{f["high_k"]:.2f} K)'
    )
    return 0


class SetRunner:
    """The `run_sets` of a Simulator, on the detailed plant (one run per set)."""

    def __init__(self, args, simulator):
        self._simulator = simulator
        self.study = make_study(args, simulator.config, simulator.lap)
        self.config, self.lap = simulator.config, simulator.lap
        self.dt_s, self.laps = self.study.dt_s, self.study.laps

    def _targets(self, target_k, target_coasting_k):
        return self._simulator._targets(target_k, target_coasting_k)

    def run_sets(self, strategy, gain_sets, target_k=None, target_coasting_k=None):
        """Kernel-layout metric rows (heat in W) of every gain set (`studies.row_from_metrics`)."""
        from dataclasses import replace

        from thermal_mgmt.model.kernel import N_METRICS
        from thermal_mgmt.studies import row_from_metrics

        base = self.config.control.pid
        rows = []
        for gains in gain_sets:
            pid = replace(
                base,
                kp_kg_k_s=float(gains[0]),
                ki_kg_k_s2=float(gains[1]),
                kd_kg_k=float(gains[2]),
            )
            run = self.study.run(
                strategy, target_k=target_k, target_coasting_k=target_coasting_k, pid_params=pid
            )
            rows.append(row_from_metrics(run.metrics, run.lap_change_k))
        return np.array(rows, dtype=float).reshape(len(rows), N_METRICS)
