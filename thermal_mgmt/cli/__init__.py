"""`thermal-mgmt`: one console script, one module per group of subcommands.

Each module in SUBCOMMAND_MODULES exposes `register(subparsers)`, which adds its subcommands and
sets `func(args) -> int` on each, and may list in NEGATIVE_VALUE_OPTIONS the options whose
values can start with '-'. A UserError anywhere becomes one line on stderr and exit 2.

Imports (the one statement of this rule): building the parser imports no numba, scipy,
matplotlib, rclpy, foxglove or bag reader, so `--help` and every usage error answer at once. The
modules import at the top what building the parser needs anyway (the modules it reads choices
and defaults from, e.g. `studies`, `topics`, `control.strategies`, keep those imports out of their
own top level); a subcommand imports inside its function what costs start-up time for the
others or is optional there (the compiled model, the graph launcher, plots, tqdm, bags).
"""
import argparse
import gc
import importlib
import os
import sys

from thermal_mgmt.errors import UserError

SUBCOMMAND_MODULES = ('thermal_mgmt.cli.offline', 'thermal_mgmt.cli.studies',
                      'thermal_mgmt.cli.calibrate', 'thermal_mgmt.cli.graph',
                      'thermal_mgmt.cli.twostage', 'thermal_mgmt.cli.bags', 'thermal_mgmt.cli.ros',
                      'thermal_mgmt.cli.record', 'thermal_mgmt.cli.fmu',
                      'thermal_mgmt.cli.hil')

# Libraries only some subcommands import (inside them), and the setup.py extra of each: without
# it such a subcommand says which extra to install, in one line.
OPTIONAL_EXTRAS = {'dask': 'cluster', 'distributed': 'cluster', 'foxglove': 'live',
                   'fmpy': 'fmi', 'pythonfmu': 'fmi', 'asammdf': 'export', 'pyarrow': 'export'}


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line (what is wrong and what is allowed) and exit 2."""

    negative_value_options = frozenset()

    def error(self, message):
        """Print one line and exit 2."""
        self.exit(2, f'{self.prog}: error: {message}\n')

    def parse_known_args(self, args=None, namespace=None):
        """Parse, reading `--kp -3:-0.5` as argparse's documented `--kp=-3:-0.5`.

        argparse takes an argument that starts with '-' and is not a plain negative number for
        an option, so such values are joined to their option with '='.
        """
        args = list(sys.argv[1:] if args is None else args)
        joined = []
        for arg in args:
            if (joined and joined[-1] in self.negative_value_options
                    and arg.startswith('-') and (arg[1:2].isdigit() or arg[1:2] == '.')):
                joined[-1] = f'{joined[-1]}={arg}'
            else:
                joined.append(arg)
        return super().parse_known_args(joined, namespace)


def build_parser():
    """The argument parser with every available subcommand registered."""
    parser = _OneLineParser(
        prog='thermal-mgmt',
        description='Cooling-water mass-flow control: offline studies and the ROS 2 node graph.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue  # a group not built yet
        module.register(sub)
        parser.negative_value_options |= set(getattr(module, 'NEGATIVE_VALUE_OPTIONS', ()))
    return parser


def main(argv=None):
    """Entry point: parse, run, map UserError to exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f'thermal-mgmt {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_EXTRAS.get((exc.name or '').partition('.')[0])
        if extra is None:
            raise
        print(f"thermal-mgmt {args.command}: error: this needs {exc.name}, which the {extra} "
              f"extra installs: pip install '.[{extra}]' (tools/setup_venv.sh installs every "
              'extra)', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'thermal-mgmt {args.command}: interrupted', file=sys.stderr)
        return 130


def console():
    """The `thermal-mgmt` command: `main`, with the process's stdout kept for what it prints.

    Native libraries write lines of their own to file descriptor 1 (Fast DDS logs transport
    warnings on std::cout), which would break --json and CSV output: descriptor 1 goes to
    stderr for them, and sys.stdout writes to the real stdout.
    """
    sys.stdout.flush()
    real = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = open(real, 'w', buffering=1 if os.isatty(real) else -1,
                      encoding=sys.stdout.encoding, errors=sys.stdout.errors)
    code = main()
    # The process ends now: the collector's passes over every object at shutdown (numba's
    # registries and caches, tens of thousands) took 0.3 s after a Monte Carlo. Objects still
    # get their refcount finalisation; only cycles are left for the OS to reclaim.
    gc.freeze()
    return code


if __name__ == '__main__':
    sys.exit(console())
