"""The life cycle of a node process: init, signals, real-time setup, main loop, clean shutdown.

    def main(args=None):
        return runtime.run_node(EnginePlant, args)

`run` (one or several nodes: `run_node`, the container) builds the nodes, then sets the process
up for real time as their parameters ask (`realtime`, `rt_priority`, `cpu_affinity`; see
thermal_mgmt.realtime): every thread that exists by then (the middleware's too) gets SCHED_FIFO
and later threads inherit it; memory is locked. Then it freezes the start-up objects out of the
cyclic GC and spins until SIGINT/SIGTERM or shutdown. A signal only ends the loop (rclpy's own
handlers would shut the context down first), so `close()` (a recorder's bag, a viewer's server)
runs while the context is valid. A main loop or clean-up stuck for HANG_EXIT_S ends the process.
Bad parameters (a UserError while the nodes are built): one line on stderr, exit 2.
"""
import faulthandler
import gc
import os
import signal
import sys
import threading

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from thermal_mgmt import realtime
from thermal_mgmt.errors import UserError

# a node process whose main loop (or clean-up) is stuck this long exits (s)
HANG_EXIT_S = 10.0
# the class closed last: its bag must hold everything the others said while closing
RECORDER_CLASS = 'RecorderNode'


class StopSignal:
    """SIGINT/SIGTERM end the main loop at once and leave the context valid.

    The executor's wait does not return to Python for a signal, and the EventsExecutor takes no
    guard conditions, so the signal's byte on a wake-up pipe lets a thread reset a cancelled
    1 ms timer of the first node, whose callback completes the future the loop spins on: the
    wait ends at once, however long its timeout.
    """

    def __init__(self):
        self.stopped = False
        self._timer = None
        self._future = None
        self._read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)
        threading.Thread(target=self._wake, name='stop-signal', daemon=True).start()

    def _on_signal(self, *_):
        self.stopped = True

    def _wake(self):
        while os.read(self._read_fd, 1):
            self.stopped = True
            if self._timer is not None:
                self._timer.reset()

    def _fire(self):
        self._timer.cancel()
        if self.stopped and not self._future.done():
            self._future.set_result(True)

    def watch(self, node):
        """The future a signal completes, in `node`'s executor (a steady-clock timer, idle)."""
        from rclpy.task import Future
        self._future = Future()
        self._timer = node.create_timer(1e-3, self._fire,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self.stopped:   # a signal before this point: the timer fires at once
            self._timer.cancel()
        return self._future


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


def spin(*nodes, stop=None):
    """Run the nodes' callbacks until `stop` (a StopSignal) or shutdown; a hang ends the process.

    An EventsExecutor (its spin() busy-loops here), driven by spin_until_future_complete of the
    stop's future: one call runs every callback of a second, where spin_once returns after each,
    so that its set-up and this loop's Python ran once per callback (see docs/performance.md).
    A signal completes the future at once, so the timeout is long (each empty wake-up costs
    CPU). The hang guard is faulthandler's watchdog thread, which needs no GIL: a node blocked
    inside the middleware (e.g. on a lock of a SIGKILLed peer) still exits, with every thread's
    traceback in its log, instead of outliving the launcher.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    executor = EventsExecutor()
    for node in nodes:
        executor.add_node(node)
    done = stop.watch(nodes[0]) if stop is not None else Future()
    while rclpy.ok() and not done.done():
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # re-armed once a second
        executor.spin_until_future_complete(done, timeout_sec=1.0)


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


def run(make_nodes, args=None):
    """The process's life: `make_nodes()` (a list), spin until a signal, close; the exit code."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopSignal()
    nodes, code = [], 0
    try:
        nodes = list(make_nodes())
        setup_realtime(nodes)
        # Everything built so far lives as long as the nodes: keep it out of the cyclic GC, whose
        # full collections would otherwise scan it all (a pause of milliseconds, a late step).
        gc.collect()
        gc.freeze()
        spin(*nodes, stop=stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except UserError as exc:
        print(f'{sys.argv[0]}: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # clean-up may hang too
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            # Set by the node itself or placed by the launcher (the recorder): the end is not
            # time-critical, and on this non-preemptible kernel a system call that spins at
            # real-time priority can keep a CPU from the very task it waits for.
            realtime.set_threads(os.SCHED_OTHER, 0)
        try:
            close_nodes(nodes)
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code


def run_node(factory, args=None):
    """`main()` of a one-node process (`factory()` builds the node): see `run`."""
    return run(lambda: [factory()], args)
