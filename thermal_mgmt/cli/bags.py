"""Bag subcommands: `bag info`, `bag recover`, `play`. One `_add_*` and one `cmd_*` per subcommand."""
import datetime
import gc
import json
import sys

from thermal_mgmt.bag import open_bag, recover_bag
from thermal_mgmt.bag.errors import BagError


def register(subparsers):
    """Add `bag {info,recover}` and `play`."""
    bag = subparsers.add_parser('bag', help='inspect and repair recorded bags')
    bag_sub = bag.add_subparsers(dest='bag_command', metavar='BAG_COMMAND', required=True)
    _add_info(bag_sub)
    _add_recover(bag_sub)
    _add_play(subparsers)


def _add_info(sub):
    p = sub.add_parser('info', help='summary of a bag, like `ros2 bag info`')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='print JSON instead of text')
    p.set_defaults(func=cmd_bag_info)


def _add_recover(sub):
    p = sub.add_parser('recover', help='repair a bag whose recorder was killed')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.set_defaults(func=cmd_bag_recover)


def _add_play(subparsers):
    p = subparsers.add_parser('play', help='republish a bag with its original timing')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    p.add_argument('--loop', action='store_true', help='play again and again until Ctrl-C')
    p.add_argument('--clock', nargs='?', type=float, const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock on bag time at HZ (default 100 when given)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='skip the first S seconds of the bag')
    p.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                   help='before playing, wait up to S seconds for a subscriber on every topic')
    p.set_defaults(func=cmd_play)


def _stamp(ns):
    t = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return f'{t:%b %d %Y %H:%M:%S}.{t.microsecond // 1000:03d} ({ns // 10**9}.{ns % 10**9:09d})'


def _size(n):
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024


def bag_summary(bag):
    """The `bag info` facts of an open bag as a JSON-ready dict."""
    return {
        'path': str(bag.path),
        'files': [str(f) for f in bag.files],
        'size_bytes': bag.size_bytes,
        'storage_id': 'mcap',
        'duration_ns': bag.duration_ns,
        'start_ns': bag.start_ns,
        'end_ns': bag.end_ns,
        'message_count': bag.message_count,
        'topics': [{'name': t.name, 'type': t.type, 'count': t.message_count,
                    'serialization_format': t.serialization_format} for t in bag.topics()],
    }


def cmd_bag_info(args):
    """Print the summary of a bag."""
    with open_bag(args.bag) as bag:
        info = bag_summary(bag)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    label = '{:<19}{}'.format
    lines = [label('Path:', info['path']),
             label('Files:', ', '.join(info['files'])),
             label('Bag size:', _size(info['size_bytes'])),
             label('Storage id:', info['storage_id']),
             label('Duration:', f"{info['duration_ns'] // 10**9}.{info['duration_ns'] % 10**9:09d}s")]
    if info['message_count']:
        lines += [label('Start:', _stamp(info['start_ns'])), label('End:', _stamp(info['end_ns']))]
    lines.append(label('Messages:', info['message_count']))
    topics = [f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
              f"Serialization Format: {t['serialization_format']}" for t in info['topics']]
    lines.append(label('Topic information:', topics[0] if topics else ''))
    lines += [' ' * 19 + t for t in topics[1:]]
    print('\n'.join(lines))
    return 0


def cmd_bag_recover(args):
    """Repair a killed recorder's bag in place (original kept as .orig)."""
    result = recover_bag(args.bag)
    if result.backup is None:
        print(f'{result.path}: already complete, {result.message_count} messages; '
              f'metadata.yaml regenerated')
    else:
        print(f'{result.path}: recovered {result.message_count} messages '
              f'(read stopped at: {result.stopped_at}); original kept as {result.backup}')
    return 0


def cmd_play(args):
    """Republish a bag (see thermal_mgmt.bag.player)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    from thermal_mgmt.bag.player import Player

    if args.rate <= 0:
        raise BagError(f'--rate must be > 0, got {args.rate}')
    with open_bag(args.bag) as bag:
        rclpy.init()
        try:
            node = rclpy.create_node('bag_player')
            executor = EventsExecutor()
            executor.add_node(node)
            player = Player(node, bag, rate=args.rate, topics=args.topics,
                            start_offset_s=args.start_offset, clock_hz=args.clock)
            try:
                if args.wait_subscribers:
                    player.wait_for_subscribers(args.wait_subscribers, executor)
                # Everything alive now is permanent: a full garbage collection pass over the
                # rclpy/numpy heap would stall the timed loop for milliseconds.
                gc.freeze()
                sent = player.play(executor, loop=args.loop)
            except ExternalShutdownException:
                print(f'thermal-mgmt play: stopped after {player.published} messages',
                      file=sys.stderr)
                return 130
            print(f'played {sent} messages from {bag.path}')
        finally:
            rclpy.try_shutdown()
    return 0
