"""The venv's ROS 2: rclpy imports with an RMW, and a pub/sub round trip works across processes."""
import os
import subprocess
import sys
import time

import pytest

# ROS_DOMAIN_ID: the session's, set by conftest.test_domain_id before this import
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy  # noqa: E402  (after the environment is set)
from rclpy.experimental import EventsExecutor  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

ECHO = '''
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('echo')
pub = node.create_publisher(Float64, 'pong', 10)
node.create_subscription(Float64, 'ping', lambda m: pub.publish(Float64(data=m.data + 1.0)), 10)
executor = EventsExecutor()
executor.add_node(node)
while rclpy.ok():
    executor.spin_once(timeout_sec=0.1)
'''


def test_rmw_is_fastdds():
    from rclpy.utilities import get_rmw_implementation_identifier
    assert get_rmw_implementation_identifier() == 'rmw_fastrtps_cpp'


@pytest.mark.ros
@pytest.mark.slow
def test_round_trip_across_processes():
    echo = subprocess.Popen([sys.executable, '-c', ECHO])
    context = rclpy.Context()  # our own: other modules may keep the default context up
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('ping', context=context)
        replies = []
        node.create_subscription(Float64, 'pong', lambda m: replies.append(m.data), 10)
        pub = node.create_publisher(Float64, 'ping', 10)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30.0
        while not replies and time.monotonic() < deadline:
            pub.publish(Float64(data=41.0))
            executor.spin_once(timeout_sec=0.05)
        assert replies and replies[0] == 42.0
    finally:
        rclpy.shutdown(context=context)
        echo.terminate()
        try:
            echo.wait(timeout=5)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()
