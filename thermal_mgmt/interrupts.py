"""Ctrl-C and SIGTERM as a request, raised as KeyboardInterrupt where it is safe.

Python raises KeyboardInterrupt between two bytecodes of the main thread. Inside rclpy's
executors that can be in the middle of a pybind11 call, which turns it into a RuntimeError
("Unable to convert call argument ...") and a traceback instead of a clean stop. A command that
spins rclpy itself (with rclpy's own signal handlers off) holds a `Deferred` and calls `check()`
after each spin; a second signal interrupts at once.

    with Deferred() as stop:
        while running:
            executor.spin_once(timeout_sec=0.05)
            stop.check()
"""
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Deferred:
    """Signal handlers that record the request; `check()` raises KeyboardInterrupt for it."""

    def __init__(self, signals=SIGNALS):
        self.signals = tuple(signals)
        self.requested = None        # the first signal's number, once one came
        self._previous = {}

    def __enter__(self):
        return self.install()

    def install(self):
        """Put the handlers in place (kept until `restore`)."""
        # handlers can be set from the main thread only; elsewhere nothing changes
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._previous[sig] = signal.getsignal(sig)
                signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        self.restore()
        return False

    def restore(self):
        """The handlers that were there before (idempotent)."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def _handle(self, signum, frame):
        if self.requested is not None:
            raise KeyboardInterrupt      # asked twice: now
        self.requested = signum

    def check(self):
        """Raise KeyboardInterrupt if a signal came."""
        if self.requested is not None:
            raise KeyboardInterrupt
