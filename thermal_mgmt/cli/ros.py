"""`thermal-mgmt topic | param`: the ros2 command habits without a full ROS install.

    thermal-mgmt topic list [-t]                 ros2 topic list [-t]
    thermal-mgmt topic echo TOPIC [--once] [--csv]
    thermal-mgmt topic hz TOPIC [--window N]
    thermal-mgmt param list|get|set|dump NODE ...

Built on rclpy's graph introspection (topic names, types, publishers' QoS) and
`rclpy.parameter_client.AsyncParameterClient` (the nodes' own parameter services); values typed
on the command line are read as `ros2 param set` reads them (`rclpy.parameter.
get_parameter_value`, YAML). `record` (thermal_mgmt.cli.record) is the third of them.
"""
import json
import os
import sys
import time

from thermal_mgmt.cli.session import CLIENT_NODE, Session
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.options import DISCOVERY_RANGES

# a new participant's discovery of a graph of ten processes takes a second or more
DISCOVERY_S = 10.0
# `topic list`: the list is complete once it has not changed for this long
STABLE_S = 1.0


def graph_options(p):
    """--domain-id, --discovery (every command that joins a running graph)."""
    p.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: inherited)')
    p.add_argument('--discovery', choices=tuple(DISCOVERY_RANGES), default='localhost',
                   help='ROS_AUTOMATIC_DISCOVERY_RANGE (default localhost)')


def register(sub):
    """Add topic, param."""
    topic = sub.add_parser('topic', help='list, echo or time the topics of a running graph')
    verbs = topic.add_subparsers(dest='verb', metavar='VERB', required=True)
    p = verbs.add_parser('list', help='the topics with a publisher or subscriber')
    p.add_argument('-t', '--show-types', action='store_true', help='with their types')
    p.add_argument('--spin-time', type=float, default=5.0, metavar='S',
                   help=f'longest wait for discovery (default 5; done once another node is '
                        f'seen and the list has not changed for {STABLE_S:g} s)')
    p.add_argument('--json', action='store_true')
    graph_options(p)
    p.set_defaults(func=cmd_topic_list)
    p = verbs.add_parser('echo', help="print a topic's messages as YAML (or CSV)")
    p.add_argument('topic')
    p.add_argument('--once', action='store_true', help='print one message and exit')
    p.add_argument('--csv', action='store_true',
                   help='one line of comma-separated values per message')
    p.add_argument('--header', action='store_true', help='with --csv: a first line of fields')
    p.add_argument('--timeout', type=float, default=None, metavar='S',
                   help='exit 1 if nothing came within S seconds of finding the topic '
                        '(default: wait)')
    graph_options(p)
    p.set_defaults(func=cmd_topic_echo)
    p = verbs.add_parser('hz', help='the receive rate of a topic')
    p.add_argument('topic')
    p.add_argument('-w', '--window', type=int, default=10000, metavar='N',
                   help='intervals the statistics cover (default 10000)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds (default: until Ctrl-C)')
    p.add_argument('--json', action='store_true', help='at the end, the statistics as JSON')
    graph_options(p)
    p.set_defaults(func=cmd_topic_hz)

    param = sub.add_parser('param', help="list, get, set or dump a running node's parameters")
    verbs = param.add_subparsers(dest='verb', metavar='VERB', required=True)
    for verb, text in (('list', 'parameter names'), ('get', 'one value'),
                       ('set', 'set one value (the node checks type and range)'),
                       ('dump', 'every value as a params-file')):
        p = verbs.add_parser(verb, help=text)
        p.add_argument('node', help='node name, e.g. /pid_controller')
        if verb in ('get', 'set'):
            p.add_argument('name', help='parameter name, e.g. control.pid.kp_kg_k_s')
        if verb == 'set':
            p.add_argument('value', help='the value, read as YAML (as ros2 param set)')
        if verb == 'dump':
            p.add_argument('-o', '--output', metavar='FILE',
                           help='write to FILE (default: stdout)')
        if verb in ('list', 'get'):
            p.add_argument('--json', action='store_true')
        graph_options(p)
        p.set_defaults(func=cmd_param)


def _own(name):
    return name.startswith(f'/{CLIENT_NODE}')


def cmd_topic_list(args):
    """`topic list`: names (and types), sorted."""
    with Session(args) as s:
        seen, stable_since = None, time.monotonic()
        deadline = time.monotonic() + max(args.spin_time, 0.0)
        own_name = s.node.get_name()
        while time.monotonic() < deadline:
            now = sorted((n, tuple(t)) for n, t in s.node.get_topic_names_and_types()
                         if not _own(n))
            # our own node's /parameter_events is there at once: the list is complete once
            # another node is seen and nothing has changed for STABLE_S (discovery of a busy
            # machine's participants can take longer than that)
            others = any(n != own_name for n in s.node.get_node_names())
            if now != seen or not others:
                seen, stable_since = now, time.monotonic()
            elif now and time.monotonic() - stable_since >= STABLE_S:
                break
            s.spin(0.1)
    seen = seen or []
    if args.json:
        print(json.dumps([{'name': n, 'types': list(t)} for n, t in seen], indent=2))
    for name, types in seen if not args.json else ():
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _echo_qos(infos):
    """Reliable / transient local where every publisher offers it (as ros2 topic echo adapts)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(depth=10,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def _message_class(type_name):
    from thermal_mgmt.bag.msgdefs import message_class
    return message_class(type_name)


def cmd_topic_echo(args):
    """`topic echo`: YAML documents separated by `---`, or CSV lines."""
    with Session(args) as s:
        # discovery first (seconds on a loaded machine); --timeout counts from then
        type_name, infos = s.publishers(args.topic, DISCOVERY_S)
        got = []
        s.node.create_subscription(_message_class(type_name), args.topic, got.append,
                                   _echo_qos(infos))
        try:
            return _echo_loop(s, args, got)
        except BrokenPipeError:   # `| head`: the reader has what it wanted
            sys.stdout = open(os.devnull, 'w')
            return 0


def _echo_loop(s, args, got):
    from thermal_mgmt.cli import ros_format
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    printed = 0
    while True:
        s.spin(0.1)
        while got:
            msg = got.pop(0)
            if args.csv:
                if args.header and not printed:
                    print(ros_format.csv_header(msg))
                print(ros_format.message_to_csv(msg), flush=True)
            else:
                print(ros_format.message_to_yaml(msg) + ros_format.SEPARATOR, flush=True)
            printed += 1
            if args.once:
                return 0
        if deadline is not None and time.monotonic() > deadline:
            if not printed:
                print(f'thermal-mgmt topic echo: no message on {args.topic} within '
                      f'{args.timeout:g} s', file=sys.stderr)
            return 0 if printed else 1


class RateWindow:
    """Receive times -> rate, min, max, std dev of the intervals over the last `window` ones."""

    def __init__(self, window):
        if window < 1:
            raise UserError(f'--window {window}: must be >= 1')
        self.window = window
        self.times = []

    def add(self, t_s):
        """One receive time (s)."""
        self.times.append(t_s)
        del self.times[:-self.window - 1]

    def stats(self):
        """{rate_hz, min_s, max_s, std_s, window} of the intervals (None before two)."""
        if len(self.times) < 2:
            return None
        import numpy as np
        gaps = np.diff(self.times)
        mean = float(gaps.mean())
        return {'rate_hz': 1.0 / mean if mean > 0 else float('inf'), 'min_s': float(gaps.min()),
                'max_s': float(gaps.max()), 'std_s': float(gaps.std()), 'window': len(gaps)}


def cmd_topic_hz(args):
    """`topic hz`: average rate once a second, as ros2 topic hz prints it."""
    with Session(args) as s:
        type_name, infos = s.publishers(args.topic, DISCOVERY_S)
        window = RateWindow(args.window)
        # raw: only the arrival time matters, no deserialisation
        s.node.create_subscription(_message_class(type_name), args.topic,
                                   lambda _: window.add(time.monotonic()), _echo_qos(infos),
                                   raw=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        next_print = time.monotonic() + 1.0
        try:
            while end is None or time.monotonic() < end:
                s.spin(0.05)
                if time.monotonic() >= next_print and not args.json:
                    next_print += 1.0
                    st = window.stats()
                    if st is None:
                        print('no new messages', flush=True)
                    else:
                        print(f'average rate: {st["rate_hz"]:.3f}\n\tmin: {st["min_s"]:.3f}s '
                              f'max: {st["max_s"]:.3f}s std dev: {st["std_s"]:.5f}s '
                              f'window: {st["window"]}', flush=True)
        except KeyboardInterrupt:
            pass
        if args.json:
            print(json.dumps({'topic': args.topic, **(window.stats() or {})}, indent=2))
    return 0


# -- param ---------------------------------------------------------------------------------------
def _node_name(name):
    return name if name.startswith('/') else f'/{name}'


def cmd_param(args):
    """`param list|get|set|dump NODE`: through the node's own parameter services."""
    from rclpy.parameter import get_parameter_value, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    node_name = _node_name(args.node)
    with Session(args) as s:
        client = AsyncParameterClient(s.node, node_name)
        deadline = time.monotonic() + DISCOVERY_S
        while not client.services_are_ready():
            if time.monotonic() > deadline:
                raise UserError(f'{node_name}: no node answers within {DISCOVERY_S:g} s (see '
                                '`thermal-mgmt status`, same --domain-id?)')
            s.spin(0.1)
        what = f'{node_name}/{args.verb}_parameters'
        if args.verb == 'set':
            from rcl_interfaces.msg import Parameter as ParameterMsg
            from rcl_interfaces.msg import ParameterType

            from thermal_mgmt.nodes.remote_params import widened
            described = s.wait(client.describe_parameters([args.name]), 5.0, what).descriptors
            value = widened(get_parameter_value(args.value), described[0].type if described
                            else ParameterType.PARAMETER_NOT_SET)
            reply = s.wait(client.set_parameters([ParameterMsg(name=args.name, value=value)]),
                           5.0, what)
            result = reply.results[0]
            if not result.successful:
                raise UserError(f'{node_name} {args.name} := {args.value}: refused '
                                f'({result.reason or "no reason given"})')
            print('Set parameter successful')
            return 0
        names = sorted(s.wait(client.list_parameters(), 5.0, what).result.names)
        if args.verb == 'list':
            print(json.dumps(names, indent=2) if args.json else '\n'.join(names))
            return 0
        wanted = [args.name] if args.verb == 'get' else names
        if args.verb == 'get' and args.name not in names:
            raise UserError(f'{node_name} has no parameter {args.name!r} (see `thermal-mgmt '
                            f'param list {node_name}`)')
        reply = s.wait(client.get_parameters(wanted), 5.0, what)
        values = {n: parameter_value_to_python(v) for n, v in zip(wanted, reply.values)}
    if args.verb == 'get':
        value = values[args.name]
        print(json.dumps(value) if args.json else value)
        return 0
    from thermal_mgmt.atomic import atomic_output
    from thermal_mgmt.cli import ros_format
    # the params-file form rclpy and `ros2 param load` read: {node: {ros__parameters: {...}}}
    text = ros_format.to_yaml({node_name: {'ros__parameters':
                                           ros_format.nested_parameters(values)}})
    if not args.output:
        print(text, end='')
        return 0
    with atomic_output(args.output, suffix='.yaml') as temp:
        with open(temp, 'w') as f:
            f.write(text)
    print(f'param dump: {args.output}')
    return 0
