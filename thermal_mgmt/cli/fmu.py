"""`fmu export`: the lumped plant (with its pump and a controller, if asked) as an FMI 2.0 FMU.

Importing an FMU is `--plant fmu:FILE.fmu` on simulate, sweep and run (docs/fmi.md).
"""
from thermal_mgmt.control.strategies import CONTROLLERS
from thermal_mgmt.fmi.naming import INPUT_MODES
from thermal_mgmt.model.plant_kinds import LUMPED


def register(sub):
    """Add `fmu export`."""
    fmu = sub.add_parser('fmu', help='FMI 2.0 co-simulation FMUs of the plant (docs/fmi.md)')
    fmu_sub = fmu.add_subparsers(dest='fmu_command', metavar='FMU_COMMAND', required=True)
    p = fmu_sub.add_parser(
        'export', help='build an FMU of the lumped plant with pythonfmu',
        description='Build an FMI 2.0 co-simulation FMU of the lumped plant: inputs engine '
                    'speed, full load and the water flow (--input command: the pump command, '
                    'the pump inside; --controller: the controller and pump inside), outputs '
                    'head and water temperature and heat flows, the config as parameters.')
    p.add_argument('--plant', default=LUMPED, choices=(LUMPED,),
                   help=f'the plant to export ({LUMPED})')
    p.add_argument('--controller', choices=CONTROLLERS, default=None,
                   help='put this controller (and the pump) inside: inputs speed and load only')
    p.add_argument('--input', choices=INPUT_MODES, default='flow', dest='input_mode',
                   help='without --controller: the water flow (default) or the pump command')
    p.add_argument('--config', default=None, metavar='FILE',
                   help='model params-file (default: the shipped config/thermal_mgmt.yaml)')
    p.add_argument('--lap', default=None, metavar='FILE',
                   help='lap of the default experiment and the mechanical calibration '
                        '(default: config/default_lap.csv)')
    p.add_argument('--laps', type=int, default=None, metavar='N',
                   help='laps of the default experiment (default: config simulation.laps)')
    p.add_argument('-o', '--output', required=True, metavar='FILE.fmu', help='the FMU to write')
    p.set_defaults(func=cmd_export)


def cmd_export(args):
    """Build the FMU and say what is in it."""
    from thermal_mgmt.cli.common import at_least, load_inputs
    from thermal_mgmt.errors import UserError
    from thermal_mgmt.fmi.export import build_fmu
    if not args.output.endswith('.fmu'):
        raise UserError(f'-o {args.output}: an FMU file name ends in .fmu')
    if args.controller and args.input_mode != 'flow':
        raise UserError('--input: not with --controller (its input is speed and load only)')
    if args.laps is not None:
        at_least('--laps', args.laps)
    args.anti_windup = None
    config, lap = load_inputs(args, gains=False)
    settings = build_fmu(config, lap, args.output, controller=args.controller,
                         input_mode=args.input_mode, laps=args.laps)
    inside = ' + '.join(x for x in ('lumped plant', 'pump' if settings['input'] == 'command'
                                    else '', settings['controller'] or '') if x)
    print(f'{args.output}: FMI 2.0 co-simulation, {inside}, {len(settings["parameters"])} '
          f'parameters, default experiment {settings["stop_time_s"]:g} s at '
          f'{settings["step_s"]:g} s')
    return 0
