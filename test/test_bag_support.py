"""Helpers of the bag tests (no tests here): isolated ROS domain, processes, publishers."""
import json
import os
import signal
import subprocess
import sys
import time

# ROS_DOMAIN_ID: the session's, set by conftest.test_domain_id before this import
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy  # noqa: E402  (after the environment is set)
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from std_msgs.msg import String  # noqa: E402

import thermal_mgmt  # noqa: E402,F401  (sets AMENT_PREFIX_PATH)

BIN = os.path.dirname(sys.executable)


def spawn(args, **kwargs):
    """Start a console script of the venv in its own process group."""
    return subprocess.Popen([os.path.join(BIN, args[0]), *args[1:]], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            **kwargs)


def stop(proc, sig=signal.SIGINT, timeout=15):
    """Send `sig`, wait for exit (kill on timeout); returns (returncode, output)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return proc.returncode, out


class Graph:
    """A node in an EventsExecutor, spun on demand by the test."""

    def __init__(self, name):
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(name)
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(end - time.monotonic(), 0)))

    def spin_until(self, predicate, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def wait_recorder_ready(self, topics, timeout=15, recorder='/recorder'):
        """Wait until the recorder's ~/ready lists every topic in `topics`."""
        seen = set()
        sub = self.node.create_subscription(
            String, f'{recorder}/ready', lambda m: seen.update(json.loads(m.data)['matched']),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        try:
            return self.spin_until(lambda: set(topics) <= seen, timeout)
        finally:
            self.node.destroy_subscription(sub)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
