"""The live view's options of `run`, `replay` and `play`: --foxglove, its address, read-only."""
import sys

from thermal_mgmt import topics
from thermal_mgmt.graph.options import RunOptions

RUN = RunOptions()   # the run options' defaults (their one home)


def add_foxglove_options(p):
    """--foxglove [PORT], --foxglove-host (run, replay, play)."""
    p.add_argument('--foxglove', nargs='?', type=int, const=topics.FOXGLOVE_PORT, default=None,
                   metavar='PORT', help='serve every topic live to Foxglove on ws://HOST:PORT '
                   f'(default port {topics.FOXGLOVE_PORT} when given)')
    p.add_argument('--foxglove-host', default=RUN.foxglove_host, metavar='HOST',
                   help='address the Foxglove server listens on '
                        f'(default {RUN.foxglove_host}: this machine only; 0.0.0.0 opens it to '
                        'the network, without authentication)')
    p.add_argument('--foxglove-read-only', action='store_true',
                   help='the live view only looks: no services, parameter changes or playback '
                        'control from Foxglove')


def check_foxglove(args):
    """One clear line for a port in use; one warning line for a bind beyond this machine."""
    if args.foxglove is None:
        return
    from thermal_mgmt.nodes.foxglove_server import check_port, exposure_warning
    check_port(args.foxglove_host, args.foxglove)
    warning = exposure_warning(args.foxglove_host, args.foxglove)
    if warning:
        print(f'thermal-mgmt {args.command}: {warning}', file=sys.stderr)
