"""The process runtime of a node: real-time setup, the main loop, hang guard, clean shutdown.

    def main(args=None):
        return runtime.run_node(EnginePlant, args)

`run_node` builds the node, then sets the process up for real time as its parameters ask
(`realtime`, `rt_priority`, `cpu_affinity`; see thermal_mgmt.realtime): every thread that
exists by then (the middleware's too) gets SCHED_FIFO and later threads inherit it; memory is
locked. Then it freezes the start-up objects out of the cyclic GC and spins until SIGINT/SIGTERM
or shutdown. A main loop or clean-up stuck for HANG_EXIT_S ends the process.
"""
import faulthandler
import gc
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from thermal_mgmt import realtime
from thermal_mgmt.errors import UserError

# a node process whose main loop (or clean-up) is stuck this long exits (s)
HANG_EXIT_S = 10.0


def setup_realtime(node):
    """Apply the node's real-time parameters to this process; warns once if not permitted."""
    node.realtime_setup = realtime.apply(node.realtime_request())
    if node.realtime_setup.warning:
        node.get_logger().warning(node.realtime_setup.warning)
    return node.realtime_setup


def spin(node):
    """Run `node`'s callbacks until shutdown; a main loop stuck for HANG_EXIT_S ends the process.

    An EventsExecutor (its spin() busy-loops here), driven by spin_until_future_complete of a
    future that never completes: one call runs every callback of a second, where spin_once
    returns after each, so that its set-up and this loop's Python ran once per callback (see
    docs/performance.md).

    A shutdown (SIGINT/SIGTERM) wakes the executor at once, so the timeout is long (each empty
    wake-up costs CPU: 0.4 % of a core per node at 20 Hz). The hang guard is faulthandler's
    watchdog thread, which needs no GIL: a node blocked inside the middleware (e.g. on a lock of
    a SIGKILLed peer) still exits, with every thread's traceback in its log, instead of
    outliving the launcher.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    executor = EventsExecutor()
    executor.add_node(node)
    never = Future()
    while rclpy.ok():
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # re-armed once a second
        executor.spin_until_future_complete(never, timeout_sec=1.0)


def run_until_signal(factory, args=None):
    """`main()` of a node that cleans up in its context: SIGINT/SIGTERM end the loop, then close.

    rclpy's own handlers would shut the context down first; here the signal only ends the loop,
    so `close()` (the recorder's bag, the viewer's server) still runs with a valid context.
    """
    import signal

    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    stop = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    node = None
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


def run_node(factory, args=None):
    """`main()` of a node: init, real-time setup, spin until SIGINT/SIGTERM/shutdown, clean up."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        setup_realtime(node)
        # Everything built so far lives as long as the node: keep it out of the cyclic GC, whose
        # full collections would otherwise scan it all (a pause of milliseconds, a late step).
        gc.collect()
        gc.freeze()
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except UserError as exc:
        print(f'{sys.argv[0]}: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # clean-up may hang too
        try:
            if node is not None:
                try:
                    node.close()
                finally:
                    node.destroy_node()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code
