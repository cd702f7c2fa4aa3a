"""`thermal-mgmt record`: the graph's recorder node alone, like `ros2 bag record`.

    thermal-mgmt record [TOPIC ...] [-a] [-e RE] [-x RE] [-o DIR] [-b BYTES] [-d S]

Records a graph that another launcher, host or `ros2 launch` started; Ctrl-C closes the bag.
"""
import os
import re

from thermal_mgmt.cli.ros import graph_options
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.options import DISCOVERY_RANGES


def register(sub):
    """Add record."""
    p = sub.add_parser('record', help='record topics of a running graph into a bag, like '
                                      '`ros2 bag record`')
    p.add_argument('topics', nargs='*', metavar='TOPIC', help='topics to record')
    p.add_argument('--topics', dest='more_topics', nargs='+', default=[], metavar='TOPIC',
                   help='topics to record (as the positional ones)')
    p.add_argument('-a', '--all', action='store_true', help='every topic (but /rosout)')
    p.add_argument('-e', '--regex', metavar='RE', help='topics whose full name matches RE')
    p.add_argument('-x', '--exclude-regex', metavar='RE', help='not the topics matching RE')
    p.add_argument('--exclude-topics', nargs='+', default=[], metavar='TOPIC',
                   help='not these topics')
    p.add_argument('-o', '--output', metavar='DIR',
                   help='bag directory (default bags/<date>_<time>); must not hold a bag')
    p.add_argument('-b', '--max-bag-size', type=int, default=0, metavar='BYTES',
                   help='split into files of at most BYTES (default 0: no split)')
    p.add_argument('-d', '--max-bag-duration', type=float, default=0.0, metavar='S',
                   help='split into files of at most S seconds (default 0: no split)')
    p.add_argument('--compression', choices=('none', 'zstd', 'lz4'), default='none',
                   help='MCAP chunk compression (default none)')
    p.add_argument('--use-sim-time', action='store_true',
                   help='log times from /clock (a graph in sim time or lock-step)')
    graph_options(p)
    p.set_defaults(func=cmd_record)




def record_selection(args):
    """(include regex, exclude regex) of the topic options, as the recorder's parameters."""
    named = list(args.topics) + list(args.more_topics)
    for option, value in (('--regex', args.regex), ('--exclude-regex', args.exclude_regex)):
        if value:
            try:
                re.compile(value)
            except re.error as exc:
                raise UserError(f'{option} {value!r}: not a regular expression ({exc})') from None
    if not (args.all or named or args.regex):
        raise UserError('say what to record: TOPIC..., --all or --regex RE (as ros2 bag record)')
    if args.all:
        include = '.*'
    else:
        include = '|'.join([re.escape(t) for t in named] + ([args.regex] if args.regex else []))
    excludes = [re.escape(t) for t in args.exclude_topics]
    if args.exclude_regex:
        excludes.append(args.exclude_regex)
    return include, '|'.join(excludes)


def cmd_record(args):
    """`record`: the recorder node in this process until Ctrl-C; its bag is then complete."""
    from pathlib import Path
    include, exclude = record_selection(args)
    if args.max_bag_size < 0 or args.max_bag_duration < 0:
        raise UserError('--max-bag-size / --max-bag-duration: must be >= 0 (0 = no splitting)')
    from thermal_mgmt.nodes import recorder
    bag_dir = args.output or recorder.default_bag_dir()
    if Path(bag_dir, 'metadata.yaml').exists() or any(Path(bag_dir).glob('*.mcap')):
        raise UserError(f'--output {bag_dir}: already holds a bag; choose a new directory')
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[args.discovery]
    from rclpy.parameter import Parameter

    from thermal_mgmt.nodes import runtime
    # parameters as values, not `-p NAME:=TEXT`: a regex is no YAML (`[ab]` would be a list)
    overrides = [Parameter('bag_dir', value=str(bag_dir)),
                 Parameter('include_regex', value=include),
                 Parameter('exclude_regex', value=exclude),
                 Parameter('compression', value=args.compression),
                 Parameter('max_bag_size', value=int(args.max_bag_size)),
                 Parameter('max_bag_duration_s', value=float(args.max_bag_duration)),
                 Parameter('use_sim_time', value=bool(args.use_sim_time))]
    code = runtime.run_node(lambda: recorder.RecorderNode(parameter_overrides=overrides),
                            ['thermal-mgmt'])
    if code:
        return code
    from thermal_mgmt.bag import open_bag
    with open_bag(bag_dir) as bag:
        print(f'recorded {bag.message_count} messages on {len(bag.topics())} topics into '
              f'{bag_dir} ({len(bag.files)} file(s))')
    return 0
