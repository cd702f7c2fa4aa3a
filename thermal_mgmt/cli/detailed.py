"""The stepped plants' part of simulate, sweep and montecarlo (`--plant detailed` or an FMU).

`simulate`, `sweep` and `montecarlo` are one implementation for every plant (cli/offline.py,
cli/studies.py): this module gives them the plant's study (`make_study`, a `DetailedStudy`) and
what the plant adds to their output (keys, CSV columns, tables). With the detailed plant the
metrics (docs/interfaces.md) describe the command position; the JSON adds `positions`,
`heat_flow_by_region_kw` and, against the mechanical reference, `heat_saving_by_region_kw`. The
mechanical reference is calibrated on the detailed plant itself (its lap maximum at the command
position = --reference-max). `simulate --csv` writes the lumped columns plus every position's
T_k, `--plot` adds a panel of every position.
"""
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


def study_of(args, gains=True):
    """The options' plant and lap as a study: a stepped plant's `DetailedStudy`, or the Simulator.

    A stepped plant (the 3D head, an FMU) comes from `make_study`, the lumped one from
    `common.make_simulator`; both run a strategy, calibrate the mechanical reference and search
    a target the same way. `gains`: --kp/--ki/--kd as overrides (`common.load_inputs`).
    """
    from thermal_mgmt.cli import common

    if wants_detailed(args):
        return make_study(args, *common.load_inputs(args, gains))
    return common.make_simulator(args, gains)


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


def simulate_facts(study, run, reference):
    """`simulate`'s JSON keys of a stepped plant: its files, positions, heat by region."""
    from thermal_mgmt.model.detailed.study import detailed_payload

    return {**_plant_facts(study), **detailed_payload(study, run, reference)}


def describe(study):
    """The plant in `simulate`'s first line."""
    if _is_detailed(study):
        engine = study.plant.params.solver['engine']
        return (f'the detailed plant ({study.plant.system.cells} cells, {engine}), command '
                f'position {study.plant.command_position}')
    return f'the FMU {study.plant.path}, command position {study.plant.command_position}'


def print_tables(payload):
    """`simulate`'s per-position and per-region tables of a stepped plant."""
    print(f'{"position":<16}{"mean K":>9}{"std K":>8}{"min K":>9}{"max K":>9}')
    for name, m in payload['positions'].items():
        print(
            f'{name:<16}{m["mean_temperature_k"]:9.2f}{m["std_temperature_k"]:8.3f}'
            f'{m["min_temperature_k"]:9.2f}{m["max_temperature_k"]:9.2f}'
        )
    print(f'{"region":<16}{"heat kW":>9}{"saving kW":>10}')
    for name, kw in payload['heat_flow_by_region_kw'].items():
        print(f'{name:<16}{kw:9.3f}{payload["heat_saving_by_region_kw"][name]:10.3f}')


def csv_columns(position_names):
    """The lumped `simulate --csv` columns, then `<position>_temperature_k` for every position."""
    from thermal_mgmt.cli.output import CSV_COLUMNS

    return CSV_COLUMNS + tuple(f'{name}_temperature_k' for name in position_names)


def write_csv(path, study, run):
    """The scored lap: the command position's series and T_k at every position, per step."""
    from thermal_mgmt.atomic import atomic_output

    series = dict(run.series, time_s=run.time_s)
    names = study.plant.position_names
    columns = csv_columns(names)
    data = [series[c] for c in columns[: -len(names)]] + list(run.position_series_k)
    with atomic_output(path) as tmp:
        np.savetxt(tmp, np.column_stack(data), delimiter=',', header=','.join(columns),
                   comments='', fmt='%.10g')


def plot_series(study, run):
    """The run's series for `simulate --plot` with every position's (a panel of its own)."""
    return dict(run.series, positions_k=dict(zip(study.plant.position_names,
                                                 run.position_series_k)))


def sweep_facts(study):
    """`studies.sweep.sweep`'s `run_facts` on a stepped plant: positions and heat by region."""
    from thermal_mgmt.model.detailed.study import detailed_payload

    def facts(run, reference):
        payload = detailed_payload(study, run, reference)
        keys = ('positions', 'heat_flow_by_region_kw') + (
            () if reference is None else ('heat_saving_by_region_kw',))
        return {key: payload[key] for key in keys}
    return facts


def sweep_config(study):
    """The sweep JSON's `config` keys of a stepped plant (and the command position)."""
    facts = _plant_facts(study)
    return {k: v for k, v in facts.items() if k in ('detailed_config', 'fmu', 'engine')}
