"""Shared test fixtures: an isolated ROS 2 domain per test session, localhost-only discovery.

The domain id is set before anything imports rclpy (pytest_configure), by `test_domain_id`:
THERMAL_MGMT_TEST_DOMAIN or the session's pid (under `pytest -n N`, each worker its own id),
within 0..101 (the safe range on Linux), so concurrent sessions on one machine do not see each
other. Graph tests get helpers to run the
CLI and to make sure no process survives. Spawned processes get SIGINT's default disposition,
as at a terminal, even when the session runs as a background job.
"""
import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


DOMAIN_ENV = 'THERMAL_MGMT_TEST_DOMAIN'
MAX_DOMAIN_ID = 101    # Linux: higher ids put DDS ports into the ephemeral range
WORKER_DOMAINS = 4     # domain ids per pytest-xdist worker (HIL job slots use base + i)


def test_domain_id():
    """The session's ROS domain id: THERMAL_MGMT_TEST_DOMAIN, else 1..101 from the pid."""
    chosen = os.environ.get(DOMAIN_ENV)
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')   # gw0, gw1, ... under pytest -n N
    if chosen is None:
        if worker.startswith('gw'):
            # from the controller's pid, WORKER_DOMAINS apart: a test's `test --jobs 2` uses
            # its id and the next (slot i: base + i), never another worker's
            return 1 + (os.getppid() + WORKER_DOMAINS * int(worker[2:])) % (
                MAX_DOMAIN_ID - WORKER_DOMAINS)
        return 1 + os.getpid() % MAX_DOMAIN_ID
    if not chosen.isdigit() or int(chosen) > MAX_DOMAIN_ID:
        raise pytest.UsageError(f'{DOMAIN_ENV}={chosen}: must be an integer in 0..{MAX_DOMAIN_ID}')
    if worker.startswith('gw'):
        return (int(chosen) + WORKER_DOMAINS * int(worker[2:])) % (MAX_DOMAIN_ID + 1)
    return int(chosen)


test_domain_id.__test__ = False   # a helper, not a test


def pytest_configure(config):
    """Isolate the session's DDS traffic (before rclpy is imported by any test module)."""
    os.environ['ROS_DOMAIN_ID'] = str(test_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # Tests send SIGINT as a terminal's Ctrl-C; a shell starts a background job (`cmd &`) with
    # SIGINT ignored, and every process a test spawns would inherit that and never see it. A
    # handled signal is reset to its default in a child, an ignored one stays ignored.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@contextlib.contextmanager
def _cores_to_ourselves():
    run = os.getppid() if os.environ.get('PYTEST_XDIST_WORKER') else os.getpid()
    path = Path(tempfile.gettempdir()) / f'thermal_mgmt_tests_realtime_{run}.lock'
    with open(path, 'a') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # the kernel drops it if this worker dies
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.fixture(scope='module')
def realtime_alone():
    """Held by a module whose graphs must have the machine's cores to themselves: another such
    module on the other pytest-xdist worker waits for it.

    The modules that measure real-time behaviour (periods, gaps, freshness), those whose two
    launchers must discover each other within a bound or whose subscriber must get every
    message of a play, and the one that runs several graphs at once. Two SCHED_FIFO graphs on
    two cores starve each other's nodes (seen: a split graph's launcher that never saw the
    other's nodes, a played bag's subscriber short of 49 messages, a watchdog takeover of
    0.36 s against its 0.1 s bound), which is a different machine from the one the bounds are
    for.
    """
    with _cores_to_ourselves():
        yield


@pytest.fixture
def realtime_alone_test():
    """`realtime_alone` for one test of a module whose other tests need no such machine."""
    with _cores_to_ourselves():
        yield


@pytest.fixture(scope='session')
def ros_domain():
    """The session's ROS_DOMAIN_ID (int)."""
    return int(os.environ['ROS_DOMAIN_ID'])


def cli_command(*args):
    """argv of `thermal-mgmt ARGS` in this interpreter."""
    return [sys.executable, '-m', 'thermal_mgmt.cli', *map(str, args)]


def descendants(pid):
    """PIDs of all live descendants of pid (from /proc)."""
    children = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(')', 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def alive(pid):
    """True if pid exists and is not a zombie."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


class Spawned:
    """Processes started by a test; all killed (with their process groups) at teardown."""

    def __init__(self):
        self.procs = []
        self.known = set()

    def start(self, argv, **kwargs):
        kwargs.setdefault('stdout', subprocess.PIPE)
        kwargs.setdefault('stderr', subprocess.PIPE)
        kwargs.setdefault('cwd', REPO)
        proc = subprocess.Popen(argv, start_new_session=True, **kwargs)
        self.procs.append(proc)
        return proc

    def remember_tree(self, proc):
        """Record the current descendants of proc (to check and clean them up later)."""
        pids = descendants(proc.pid)
        self.known.update(pids)
        return pids

    def cleanup(self):
        for proc in self.procs:
            self.known.update(descendants(proc.pid))
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(5)
        for pid in self.known:
            if alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


@pytest.fixture
def spawned():
    """Start processes that never outlive the test."""
    s = Spawned()
    yield s
    s.cleanup()


def wait_for_line(stream, needle, timeout_s):
    """Read lines from a text stream until one contains needle; returns the lines read."""
    import selectors
    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    lines, deadline = [], time.monotonic() + timeout_s
    buf = b''
    while time.monotonic() < deadline:
        if not sel.select(timeout=max(deadline - time.monotonic(), 0.01)):
            continue
        chunk = os.read(stream.fileno(), 4096)
        if not chunk:
            break
        buf += chunk
        while b'\n' in buf:
            line, buf = buf.split(b'\n', 1)
            text = line.decode(errors='replace')
            lines.append(text)
            if needle in text:
                return lines
    raise AssertionError(f'"{needle}" not seen within {timeout_s} s; got: {lines[-10:]}')


def write_test_lap(path, duration_s=20.0, constant=False):
    """A short lap file: a straight, braking, a corner, acceleration (or a constant point)."""
    import numpy as np

    from thermal_mgmt.model.lap import Lap, write_lap
    t = np.arange(0.0, duration_s + 1e-9, 0.5)
    if constant:
        speed = np.full(t.size, 7000.0)
        full = np.ones(t.size, dtype=bool)
    else:
        phase = t / duration_s
        speed = 6000.0 + 2500.0 * np.sin(2 * np.pi * phase) ** 2
        full = ~((phase > 0.45) & (phase < 0.6))
        speed[-1], full[-1] = speed[0], full[0]
    write_lap(path, Lap(t, speed, full), comment='test lap')
    return path


class TopicCounter:
    """Counts the messages of topics in this process (a waits-not-sleeps helper for graph tests).

    `wait(topic, count, timeout_s)` spins until `count` more messages than at the call arrived
    on `topic` (best effort, so it matches reliable and best-effort publishers alike) and fails
    the test at the deadline.
    """

    def __init__(self, name='test_topic_counter'):
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        self.rclpy = rclpy
        self.owned = not rclpy.ok()   # other modules' fixtures may keep the default context up
        if self.owned:
            rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name)
        self.counts = {}

    def watch(self, topic, msg_type):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.counts.setdefault(topic, 0)

        def seen(_):
            self.counts[topic] += 1
        self.node.create_subscription(msg_type, topic, seen, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))

    def spin_until(self, condition, timeout_s):
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def wait(self, topic, count, timeout_s):
        target = self.counts[topic] + count
        assert self.spin_until(lambda: self.counts[topic] >= target, timeout_s), \
            f'{topic}: {self.counts[topic] - target + count} of {count} messages in {timeout_s} s'

    def close(self):
        self.node.destroy_node()
        if self.owned:
            self.rclpy.shutdown()
