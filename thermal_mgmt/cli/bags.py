"""Bag subcommands: `bag info`, `bag recover`, `bag export`, `play`, `analyze`, `plot`.

One `_add_*` and one `cmd_*` per subcommand.
"""
import contextlib
import datetime
import gc
import json
import os
import sys

from thermal_mgmt import topics
from thermal_mgmt.cli.output import format_metrics, print_json

LIVE_VIEW_WAIT_S = 15.0   # `play --foxglove`: wait this long for the server's subscriptions
PLAYBACK_CLOCK_HZ = 100.0  # `play --foxglove`: /clock for the live view when --clock is not given


def register(subparsers):
    """Add `bag {info,recover,export}`, `play`, `analyze` and `plot`."""
    bag = subparsers.add_parser('bag', help='inspect and repair recorded bags')
    bag_sub = bag.add_subparsers(dest='bag_command', metavar='BAG_COMMAND', required=True)
    _add_info(bag_sub)
    _add_recover(bag_sub)
    _add_export(bag_sub)
    _add_play(subparsers)
    _add_analyze(subparsers)
    _add_plot(subparsers)


def _add_run_bag_args(p, reference_help, lap_verb):
    p.add_argument('bag', help='run bag (directory or .mcap file)')
    p.add_argument('--reference', metavar='BAG', help=reference_help)
    p.add_argument('--lap', type=int, default=None, metavar='N',
                   help=f'lap to {lap_verb}, 1-based (default: the last recorded lap)')
    p.add_argument('--config', metavar='FILE',
                   help='model params-file for bags without run facts (default: shipped config)')


def _add_analyze(subparsers):
    p = subparsers.add_parser('analyze', help='metrics of a recorded run (the simulate schema)',
                              description='Metrics of one lap of a run bag, with the definitions '
                                          'of `simulate`; with --reference, the heat saving and '
                                          'the differences against a reference run.')
    _add_run_bag_args(p, 'reference run, e.g. the mechanical pump', 'score')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.set_defaults(func=cmd_analyze)


def _add_plot(subparsers):
    p = subparsers.add_parser('plot', help='PNG of a recorded run over one lap',
                              description='Head and water temperature, flow and heat flow over '
                                          'one lap of a run bag, controller switches marked; '
                                          'with --reference, a second run in grey.')
    _add_run_bag_args(p, 'a second run drawn in grey', 'plot')
    p.add_argument('-o', '--output', required=True, metavar='PNG', help='output PNG')
    p.set_defaults(func=cmd_plot)


def _add_info(sub):
    p = sub.add_parser('info', help='summary of a bag, like `ros2 bag info`')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='print JSON instead of text')
    p.set_defaults(func=cmd_bag_info)


def _add_recover(sub):
    p = sub.add_parser('recover', help='repair a bag whose recorder was killed')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.set_defaults(func=cmd_bag_recover)


def _add_export(sub):
    p = sub.add_parser('export', help='numeric topics to MDF4, CSV or Parquet (docs/export.md)')
    p.add_argument('bag', help='bag directory or .mcap file')
    # the formats are checked by bag.export (their one home), which the parser does not import
    p.add_argument('--format', default=None, metavar='FORMAT',
                   help='mdf4, csv or parquet (default: from the suffix of -o)')
    p.add_argument('-o', '--output', required=True, metavar='FILE', help='output file')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='export only these topics')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=cmd_bag_export)


def _add_play(subparsers):
    p = subparsers.add_parser('play', help='republish a bag with its original timing')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    p.add_argument('--loop', action='store_true', help='play again and again until Ctrl-C')
    p.add_argument('--clock', nargs='?', type=float, const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock on bag time at HZ (default 100 when given)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    p.add_argument('-x', '--exclude-regex', '--exclude', dest='exclude_regex', metavar='RE',
                   help='do not play the topics whose full name matches RE')
    p.add_argument('--exclude-topics', nargs='+', default=[], metavar='TOPIC',
                   help='do not play these topics')
    p.add_argument('--start-paused', action='store_true',
                   help='start paused (resume with space, or the ~/resume service)')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='skip the first S seconds of the bag')
    p.add_argument('--playback-duration', type=float, default=None, metavar='S',
                   help='play only S seconds of bag time (from the start offset)')
    p.add_argument('--playback-until', type=float, default=None, metavar='S',
                   help='stop at bag time S (seconds since the epoch, as the bag info Start/End)')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    from thermal_mgmt.cli.foxglove_options import add_foxglove_options
    add_foxglove_options(p)
    p.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                   help='before playing, wait up to S seconds for a subscriber on every topic '
                        f'(default 0; {LIVE_VIEW_WAIT_S:g} with --foxglove: its server)')
    p.add_argument('--nice', type=int, default=-5,
                   help='priority adjustment (default -5: timing ahead of other load when '
                        'permitted; 0 = off)')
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
        'messages_lost': bag.messages_lost,
        'topics': [{'name': t.name, 'type': t.type, 'count': t.message_count,
                    'serialization_format': t.serialization_format} for t in bag.topics()],
    }


def cmd_bag_info(args):
    """Print the summary of a bag."""
    from thermal_mgmt.bag import open_bag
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
             label('Duration:', f"{info['duration_ns'] / 1e9:.9f}s")]
    if info['message_count']:
        lines += [label('Start:', _stamp(info['start_ns'])), label('End:', _stamp(info['end_ns']))]
    lines.append(label('Messages:', info['message_count']))
    lost = info['messages_lost']
    lines.append(label('Messages lost:', ', '.join(f'{t}: {n}' for t, n in lost.items())
                       if lost else 0))
    topics = [f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
              f"Serialization Format: {t['serialization_format']}" for t in info['topics']]
    lines.append(label('Topic information:', topics[0] if topics else ''))
    lines += [' ' * 19 + t for t in topics[1:]]
    print('\n'.join(lines))
    return 0


def cmd_bag_recover(args):
    """Repair a killed recorder's bag in place (original kept as .orig)."""
    from thermal_mgmt.bag import recover_bag
    result = recover_bag(args.bag)
    if result.backup is None:
        print(f'{result.path}: already complete, {result.message_count} messages; '
              f'metadata.yaml regenerated')
    else:
        print(f'{result.path}: recovered {result.message_count} messages '
              f'(read stopped at: {result.stopped_at}); original kept as {result.backup}')
    return 0


def cmd_bag_export(args):
    """Write a bag's numeric topics as channels with units (thermal_mgmt.bag.export)."""
    from thermal_mgmt.bag.export import export_bag
    from thermal_mgmt.progress import ProgressLine
    summary = export_bag(args.bag, args.output, args.format, args.topics, ProgressLine())
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['output']}: {len(summary['channels'])} channels of "
              f"{len(summary['topics'])} topics, {summary['messages']} messages "
              f"({summary['format']}; left out, no numeric field or no message: "
              f"{', '.join(summary['skipped_topics']) or '-'})")
    return 0


def cmd_play(args):
    """Republish a bag (see thermal_mgmt.nodes.bag_player)."""
    from thermal_mgmt.bag import open_bag
    from thermal_mgmt.bag.errors import BagError
    from thermal_mgmt.bag.keyboard import Keyboard
    from thermal_mgmt.cli.foxglove_options import check_foxglove

    if args.rate <= 0:
        raise BagError(f'--rate must be > 0, got {args.rate}')
    until_ns = None if args.playback_until is None else int(args.playback_until * 1e9)
    check_foxglove(args)
    if args.foxglove is not None and not args.clock and not args.foxglove_read_only:
        # Foxglove's playback controls show the bag time: the live view follows /clock
        args.clock = PLAYBACK_CLOCK_HZ
    with open_bag(args.bag) as bag, Keyboard() as keyboard:
        args.playback_range = _playback_range(bag, args, until_ns)
        with _live_view(args) as live:
            return _play(args, bag, keyboard, live, until_ns)


def _playback_range(bag, args, until_ns):
    """(start, end) bag time ns that `play` will cover (Foxglove's playback range)."""
    start = bag.start_ns + int(args.start_offset * 1e9)
    ends = [bag.end_ns] + ([until_ns] if until_ns is not None else []) + (
        [start + int(args.playback_duration * 1e9)] if args.playback_duration else [])
    return start, max(min(ends), start + 1)


def _play(args, bag, keyboard, live, until_ns):
    """The playback of `cmd_play` in this process, the live view (if any) running."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from thermal_mgmt.nodes.bag_player import PLAYER_NODE, Player
    from thermal_mgmt.progress import ProgressLine
    if args.nice:   # after the live view started: it stays at normal priority
        try:
            os.nice(args.nice)  # negative: timing ahead of other load (needs privileges)
        except OSError:
            pass
    rclpy.init()
    try:
        if live is not None:
            print(f'thermal-mgmt play: Foxglove server on ws://{args.foxglove_host}:'
                  f'{args.foxglove}', file=sys.stderr)
        node = rclpy.create_node(PLAYER_NODE)
        executor = EventsExecutor()
        executor.add_node(node)
        player = Player(node, bag, rate=args.rate, topics=args.topics,
                        exclude=_play_exclusion(args), start_offset_s=args.start_offset,
                        clock_hz=args.clock, duration_s=args.playback_duration,
                        until_ns=until_ns, progress=ProgressLine(enabled=not args.quiet),
                        keyboard=keyboard, start_paused=args.start_paused)
        try:
            # the live view subscribes to every topic: wait for it (it then shows it all)
            wait_s = args.wait_subscribers or (LIVE_VIEW_WAIT_S if live else 0.0)
            if wait_s:
                player.wait_for_subscribers(wait_s, executor)
            # Everything alive now is permanent: a full garbage collection pass over the
            # rclpy/numpy heap would stall the timed loop for milliseconds.
            gc.freeze()
            sent = player.play(executor, loop=args.loop)
        except ExternalShutdownException:
            player.progress.finish()
            print(f'thermal-mgmt play: stopped after {player.published} messages',
                  file=sys.stderr)
            return 130
        print(f'played {sent} messages from {bag.path}')
    finally:
        try:
            rclpy.try_shutdown()
        except _rclpy.RCLError:
            pass   # rclpy's own SIGINT handler shut the context down at the same moment
    return 0


def _play_exclusion(args):
    """One regex of --exclude-regex and --exclude-topics (None: nothing excluded)."""
    import re
    parts = [re.escape(t) for t in args.exclude_topics]
    if args.exclude_regex:
        parts.append(args.exclude_regex)
    return '|'.join(parts) or None


@contextlib.contextmanager
def _live_view(args):
    """The Foxglove server process of `play --foxglove` (None without), stopped at the end."""
    if args.foxglove is None:
        yield None
        return
    import tempfile

    from thermal_mgmt.graph.supervisor import Supervisor
    from thermal_mgmt.nodes.foxglove_server import server_command
    with tempfile.TemporaryDirectory(prefix='thermal_mgmt_play_') as logs:
        processes = Supervisor(logs)
        try:
            processes.spawn(topics.FOXGLOVE_NODE, server_command(
                args.foxglove, args.foxglove_host, sim_time=bool(args.clock),
                read_only=args.foxglove_read_only, playback=args.playback_range),
                dict(os.environ))
            yield processes
        finally:
            processes.stop()


def _config(args):
    if not args.config:
        return None
    from thermal_mgmt.model.params import load_config
    return load_config(args.config)


def _run_label(info, path):
    controller = info.get('controller', '?')
    target = info.get('target_k') if controller != 'mechanical' else None
    return f'{controller}' + (f', target {target:.1f} K' if target else '') + f' ({path})'


def cmd_analyze(args):
    """Run `analyze`."""
    from thermal_mgmt.analysis import resolved_metrics, run_metrics, timing_metrics
    from thermal_mgmt.model.metrics import METRIC_KEYS, heat_saving
    config = _config(args)
    metrics, series = run_metrics(args.bag, config=config, lap=args.lap)
    payload = {'bag': args.bag, 'lap': series.scored_lap, 'run': series.info, 'metrics': metrics}
    timing = timing_metrics(series)
    if timing:
        payload['timing'] = timing
    positions, regions = resolved_metrics(series, series.scored)
    if positions:
        payload.update(positions=positions, heat_flow_by_region_kw=regions)
    extra = []
    if args.reference:
        reference, ref_series = run_metrics(args.reference, config=config, lap=args.lap)
        _, ref_regions = resolved_metrics(ref_series, ref_series.scored)
        if regions and set(ref_regions) == set(regions):
            payload['heat_saving_by_region_kw'] = {k: ref_regions[k] - v
                                                   for k, v in regions.items()}
        saving_kw, share = heat_saving(metrics, reference)
        metrics['heat_saving_kw'] = saving_kw
        payload['heat_saving_share'] = share
        payload['reference'] = {'bag': args.reference, 'run': ref_series.info,
                                'metrics': reference}
        payload['differences'] = {k: metrics[k] - reference[k] for k in METRIC_KEYS}
        extra = [('heat_saving_share', share)]
    if args.json:
        print_json(payload)
        return 0
    print(f'{_run_label(series.info, args.bag)}: lap {series.scored_lap} of '
          f'{series.laps_recorded}')
    if timing:
        print(f'timing (whole run): missed {timing["missed_periods"]} of {timing["periods"]} '
              f'periods ({timing["missed_pct"]:.3f} %), jitter p50 '
              f'{timing["period_jitter_p50_ms"]:.3f} / p99 {timing["period_jitter_p99_ms"]:.3f} / '
              f'max {timing["period_jitter_max_ms"]:.2f} ms, sensor-to-actuator p99 '
              f'{timing["sensor_to_actuator_p99_ms"]:.3f} ms')
    if not args.reference:
        print(format_metrics(metrics))
        _print_resolved(payload)
        return 0
    print(f'reference: {_run_label(ref_series.info, args.reference)}')
    width = max(len(k) for k in METRIC_KEYS)
    print(f'{"":<{width}}  {"run":>10}  {"reference":>10}  {"difference":>10}')
    for key in METRIC_KEYS:
        print(f'{key:<{width}}  {metrics[key]:>10.4g}  {reference[key]:>10.4g}  '
              f'{metrics[key] - reference[key]:>+10.4g}')
    print(format_metrics({}, [('heat_saving_kw', metrics['heat_saving_kw'])] + extra))
    _print_resolved(payload)
    return 0


def bag_label(bag, lap):
    """What a run is: its bag's name and its controllers in order (`run_A: mechanical -> pid`)."""
    name = os.path.basename(os.path.normpath(os.fspath(bag)))
    return f'{name}: {" -> ".join(lap.controllers) or "?"}'


def _print_resolved(payload):
    """The positions and regions of a resolved plant's run (nothing for the lumped plant)."""
    if 'positions' not in payload:
        return
    width = max(len(name) for name in payload['positions'])
    print(f'{"position":<{width}}  {"mean K":>8}  {"std K":>6}  {"min K":>8}  {"max K":>8}')
    for name, m in payload['positions'].items():
        print(f'{name:<{width}}  {m["mean_temperature_k"]:8.2f}  {m["std_temperature_k"]:6.2f}  '
              f'{m["min_temperature_k"]:8.2f}  {m["max_temperature_k"]:8.2f}')
    saving = payload.get('heat_saving_by_region_kw', {})
    width = max(len(name) for name in payload['heat_flow_by_region_kw'])
    print(f'{"region":<{width}}  {"gas-side kW":>11}' + (f'  {"saving kW":>9}' if saving else ''))
    for name, kw in payload['heat_flow_by_region_kw'].items():
        print(f'{name:<{width}}  {kw:11.3f}' + (f'  {saving[name]:9.3f}' if saving else ''))


def plot_bag(bag, output, reference=None, config=None, lap=None):
    """Write the lap figure of a run bag (and a reference run in grey) to `output`; say so."""
    draw_bag_plot(bag, output, reference, config, lap)
    print(f'plot: {output}')


def draw_bag_plot(bag, output, reference=None, config=None, lap=None):
    """Write the lap figure of a run bag (and a reference run in grey) to `output`."""
    from thermal_mgmt.analysis import lap_series
    from thermal_mgmt.atomic import atomic_output
    from thermal_mgmt.plots.lap import plot_lap_series  # matplotlib: only when plotting
    run = lap_series(bag, config=config, lap=lap)
    ref = lap_series(reference, config=config, lap=lap) if reference else None
    with atomic_output(output, suffix='.png') as temp:
        plot_lap_series(temp, run.time_s, run.series,
                        reference=ref.series if ref else None,
                        reference_time_s=ref.time_s if ref else None,
                        title=f'{_run_label(run.info, bag)}, lap {run.lap}',
                        label=bag_label(bag, run),
                        reference_label=bag_label(reference, ref) if ref else '',
                        events=run.events, reference_events=ref.events if ref else ())


def cmd_plot(args):
    """Run `plot`."""
    plot_bag(args.bag, args.output, reference=args.reference, config=_config(args), lap=args.lap)
    return 0
