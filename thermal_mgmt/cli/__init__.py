"""`thermal-mgmt`: one console script, one module per group of subcommands.

Each module in SUBCOMMAND_MODULES exposes `register(subparsers)`, which adds its subcommands and
sets `func(args) -> int` on each. A UserError anywhere becomes one line on stderr and exit 2.
"""
import argparse
import importlib
import sys

from thermal_mgmt.errors import UserError

SUBCOMMAND_MODULES = ('thermal_mgmt.cli.offline', 'thermal_mgmt.cli.studies', 'thermal_mgmt.cli.graph',
                      'thermal_mgmt.cli.twostage',
                      'thermal_mgmt.cli.bags')


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line (what is wrong and what is allowed) and exit 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message}\n')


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
    except KeyboardInterrupt:
        print(f'thermal-mgmt {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
