"""Options and helpers shared by the offline subcommands."""
import argparse
import json

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.metrics import METRIC_KEYS
from thermal_mgmt.model.params import ANTI_WINDUP_MODES, check_temperature_k, load_config
from thermal_mgmt.model.simulate import STRATEGIES, Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path


def add_model_options(parser, strategy=True):
    """--config, --lap, --dt, --laps, --anti-windup, gains (and --strategy)."""
    if strategy:
        parser.add_argument('--strategy', required=True, choices=STRATEGIES,
                            help='flow strategy')
    parser.add_argument('--config', default=None, metavar='FILE',
                        help='model params-file (default: the shipped config/thermal_mgmt.yaml)')
    parser.add_argument('--lap', default=None, metavar='FILE',
                        help='lap CSV (default: config/default_lap.csv)')
    parser.add_argument('--laps', type=int, default=None, metavar='N',
                        help='laps to run; metrics from the last (default: config simulation.laps)')
    parser.add_argument('--dt', type=float, default=None, metavar='S',
                        help='control step in s (default: config control.period_s)')
    parser.add_argument('--anti-windup', choices=ANTI_WINDUP_MODES, default=None,
                        help='PID anti-windup (default: config; the paper used none)')
    parser.add_argument('--kp', type=float, default=None, help='kP, kg/(K s) (<= 0)')
    parser.add_argument('--ki', type=float, default=None, help='kI, kg/(K s^2) (<= 0)')
    parser.add_argument('--kd', type=float, default=None, help='kD, kg/K (<= 0)')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')


def load_inputs(args):
    """(ModelConfig with the command-line PID overrides, Lap) from the common options."""
    config = load_config(args.config or default_config_path())
    changes = {name: value for name, value in (
        ('kp_kg_k_s', args.kp), ('ki_kg_k_s2', args.ki), ('kd_kg_k', args.kd),
        ('anti_windup', args.anti_windup)) if value is not None}
    if changes:
        config = config.with_pid(**changes)
    lap = load_lap(args.lap or default_lap_path())
    return config, lap


def make_simulator(args):
    """A Simulator for the common options."""
    config, lap = load_inputs(args)
    return Simulator(config, lap, dt_s=args.dt, laps=args.laps)


def temperature_option(value):
    """The argparse type of a temperature in K."""
    try:
        return check_temperature_k(value)
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def format_metrics(metrics, extra=()):
    """A two-column table of the metrics schema (plus extra (key, value) rows)."""
    rows = [(key, metrics[key]) for key in METRIC_KEYS if key in metrics] + list(extra)
    width = max(len(key) for key, _ in rows)
    return '\n'.join(f'{key:<{width}}  {value:.4g}' if isinstance(value, float) else
                     f'{key:<{width}}  {value}' for key, value in rows)


def print_json(payload):
    """Print a JSON document (sorted keys, stable for scripts)."""
    print(json.dumps(payload, indent=2, sort_keys=True))
