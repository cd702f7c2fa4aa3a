"""The model options of the offline subcommands and the Simulator they describe."""
import argparse

from thermal_mgmt.control.strategies import CONTROLLERS
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import ANTI_WINDUP_MODES, check_temperature_k, load_config
from thermal_mgmt.paths import default_config_path, default_lap_path

_GAIN_OVERRIDES = (('kp', 'kp_kg_k_s'), ('ki', 'ki_kg_k_s2'), ('kd', 'kd_kg_k'))
# `simulate`, the studies and `run` resolve --anti-windup alike: the model config's value
ANTI_WINDUP_HELP = ("PID anti-windup (default: the model config's control.pid.anti_windup, "
                    "shipped none as in the paper's runs; the same for simulate and run)")


def add_anti_windup_option(parser, choices=ANTI_WINDUP_MODES):
    """--anti-windup: unset means the model config's `control.pid.anti_windup`."""
    parser.add_argument('--anti-windup', choices=choices, default=None, help=ANTI_WINDUP_HELP)


def add_model_options(parser, strategy=True, gains=True):
    """Add the model options: --config, --lap, --laps, --dt, --anti-windup, --json.

    Also --strategy and the gain overrides --kp/--ki/--kd, unless the subcommand gives those a
    meaning of its own (`montecarlo`: sampling ranges).
    """
    if strategy:
        parser.add_argument('--strategy', required=True, choices=CONTROLLERS,
                            help='flow strategy')
    parser.add_argument('--config', default=None, metavar='FILE',
                        help='model params-file (default: the shipped config/thermal_mgmt.yaml)')
    parser.add_argument('--lap', default=None, metavar='FILE',
                        help='lap CSV (default: config/default_lap.csv)')
    parser.add_argument('--laps', type=int, default=None, metavar='N',
                        help='laps to run, metrics of the last (default: config simulation.laps)')
    parser.add_argument('--dt', type=float, default=None, metavar='S',
                        help='control step in s (default: config control.period_s)')
    add_anti_windup_option(parser)
    if gains:
        parser.add_argument('--kp', type=float, default=None, help='kP, kg/(K s) (<= 0)')
        parser.add_argument('--ki', type=float, default=None, help='kI, kg/(K s^2) (<= 0)')
        parser.add_argument('--kd', type=float, default=None, help='kD, kg/K (<= 0)')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')


def load_inputs(args, gains=True):
    """(ModelConfig with the command-line PID overrides, Lap) from the model options."""
    config = load_config(args.config or default_config_path())
    changes = {'anti_windup': args.anti_windup} if args.anti_windup is not None else {}
    if gains:
        changes.update({name: getattr(args, option) for option, name in _GAIN_OVERRIDES
                        if getattr(args, option) is not None})
    if changes:
        config = config.with_pid(**changes)
    return config, load_lap(args.lap or default_lap_path())


def make_simulator(args, gains=True):
    """A Simulator for the model options (`gains`: apply --kp/--ki/--kd as overrides)."""
    from thermal_mgmt.model.simulate import Simulator
    config, lap = load_inputs(args, gains)
    return Simulator(config, lap, dt_s=args.dt, laps=args.laps)


def temperature_option(value):
    """The argparse type of a temperature in K."""
    try:
        return check_temperature_k(value)
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def at_least(option, value, low=1):
    """`value` if it is >= low, else a UserError naming the option."""
    if value < low:
        raise UserError(f'{option} {value}: must be >= {low}')
    return value
