"""A process that runs several nodes of the graph on one executor (a composition container).

    python -m thermal_mgmt.graph.container MODULE:CLASS:NAME ... --ros-args --params-file FILE

`run --processes FILE` starts one per group of the layout with more than one node; the launcher
itself hosts every node this way with `--processes single`. Nodes are created by name (no
`__node` remap, which would rename every node of the process); SIGINT/SIGTERM stop the loop,
then the nodes close (the recorder last, so its bag is complete) while the context is valid.
"""
import faulthandler
import gc
import importlib
import math
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from thermal_mgmt import realtime
from thermal_mgmt.errors import UserError
from thermal_mgmt.nodes.runtime import HANG_EXIT_S

RECORDER_CLASS = 'RecorderNode'


def node_argument(spec):
    """The command-line form of a NodeSpec: MODULE:CLASS:NAME."""
    return f'{spec.module}:{spec.cls}:{spec.name}'


def create_nodes(entries):
    """Nodes from (module, class, name) entries, in order."""
    nodes = []
    for module, cls, name in entries:
        mod = importlib.import_module(f'thermal_mgmt.nodes.{module}')
        nodes.append(getattr(mod, cls)(node_name=name))
    return nodes


def close_nodes(nodes):
    """close() then destroy every node: the recorder last (its bag must close completely)."""
    ordered = sorted(nodes, key=lambda n: type(n).__name__ == RECORDER_CLASS)
    for node in ordered:
        try:
            node.close()
        except Exception:  # noqa: BLE001 - teardown goes on
            pass
    for node in ordered:
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001
            pass


def setup_realtime(nodes):
    """One real-time setup for the process: the most demanding request of its nodes."""
    requests = [n.realtime_request() for n in nodes if hasattr(n, 'realtime_request')]
    if not requests:
        return None
    setup = realtime.apply(max(requests, key=lambda r: (r.policy != 'off', r.priority)))
    for node in nodes:
        node.realtime_setup = setup
    if setup.warning:
        nodes[0].get_logger().warning(setup.warning)
    return setup


def main(argv=None):
    """Run the named nodes until SIGINT/SIGTERM (exit 2 with one line on bad parameters)."""
    argv = list(sys.argv if argv is None else argv)
    ros_at = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    entries = [tuple(a.split(':', 2)) for a in argv[1:ros_at]]
    if not entries or any(len(e) != 3 for e in entries):
        print(f'{argv[0]}: error: give MODULE:CLASS:NAME for each node', file=sys.stderr)
        return 2
    stop = []
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    nodes, code = [], 0
    try:
        nodes = create_nodes(entries)
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        setup_realtime(nodes)
        gc.collect()   # the long-lived setup out of the cyclic GC (as runtime.run_node)
        gc.freeze()
        armed_s = -math.inf
        while not stop and rclpy.ok():
            now = time.monotonic()
            if now - armed_s > 1.0:   # a loop stuck HANG_EXIT_S ends the process (no orphan)
                faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)
                armed_s = now
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except UserError as exc:
        print(f'{argv[0]}: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # clean-up may hang
        try:
            close_nodes(nodes)
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code


if __name__ == '__main__':
    sys.exit(main())
