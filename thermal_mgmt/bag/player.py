"""Republish a bag with its original timing: `Player(node, bag, ...)`.

Messages go out as raw CDR bytes on publishers created with the recorded offered QoS
(`qos.playback_profile`), at `log_time` deltas divided by `rate`. With `clock_hz`, /clock
(rosgraph_msgs/Clock) is published at that rate on bag time. Waits are done by spinning the
given executor (so other nodes in the process keep running) up to `_EXECUTOR_MARGIN_S` before
the deadline (its wake-ups are coarse), then sleeping up to `_SLEEP_MARGIN_S` before it (a
sleep oversleeps ~0.1-0.3 ms here), then busy-waiting: the player holds a core only for the
last fraction of a millisecond, which leaves CPU to the subscribers it is timed against.
"""
import itertools
import time

from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from thermal_mgmt.bag import msgdefs, qos
from thermal_mgmt.bag.errors import BagError, UnknownTypeError

_EXECUTOR_MARGIN_S = 0.002
_SLEEP_MARGIN_S = 0.0004
_SETTLE_S = 0.2
_CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
CLOCK_TOPIC = '/clock'


class Player:
    """Publishers for a bag's topics on `node`, and the timed loop that feeds them."""

    def __init__(self, node, bag, *, rate=1.0, topics=None, start_offset_s=0.0, clock_hz=0.0):
        if rate <= 0:
            raise BagError(f'rate must be > 0, got {rate}')
        if clock_hz < 0:
            raise BagError(f'clock rate must be >= 0, got {clock_hz}')
        self.node = node
        self.bag = bag
        self.rate = rate
        self.clock_hz = clock_hz
        self.start_ns = bag.start_ns + int(start_offset_s * 1e9)
        known = {t.name: t for t in bag.topics()}
        wanted = list(known) if topics is None else list(topics)
        if missing := [t for t in wanted if t not in known]:
            raise BagError(f'topics not in {bag.path}: {", ".join(missing)}')
        self.publishers = {}
        for name in wanted:
            info = known[name]
            try:
                msg_class = msgdefs.message_class(info.type)
            except UnknownTypeError as exc:
                node.get_logger().warning(f'not playing {name}: {exc}')
                continue
            self.publishers[name] = node.create_publisher(
                msg_class, name, qos.playback_profile(info.offered_qos_profiles))
        self.clock_publisher = (node.create_publisher(Clock, CLOCK_TOPIC, _CLOCK_QOS)
                                if clock_hz else None)
        self.published = 0

    def wait_for_subscribers(self, timeout_s, executor=None):
        """Wait until every publisher is matched (True) or `timeout_s` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() for p in self.publishers.values()):
                # A writer sees the match before the reader side is ready for data; without
                # this settling time the first samples arrive late (or not at all).
                self._idle(_SETTLE_S, executor)
                return True
            self._idle(min(0.05, deadline - time.monotonic()), executor)
        return False

    @staticmethod
    def _idle(seconds, executor):
        if seconds <= 0:
            return
        if executor is not None:
            executor.spin_once(timeout_sec=seconds)
        else:
            time.sleep(seconds)

    def _wait_until(self, target, executor, clock_state):
        """Sleep until perf_counter() reaches `target`, publishing /clock when due meanwhile."""
        while True:
            now = time.perf_counter()
            if clock_state is not None and now >= clock_state['next']:
                self._publish_clock(clock_state, now)
                continue
            remaining = target - now
            if remaining <= 0:
                return
            if clock_state is not None:
                remaining = min(remaining, clock_state['next'] - now)
            if remaining > _EXECUTOR_MARGIN_S:
                self._idle(remaining - _EXECUTOR_MARGIN_S, executor)
            elif remaining > _SLEEP_MARGIN_S:
                time.sleep(remaining - _SLEEP_MARGIN_S)

    def _publish_clock(self, clock_state, now):
        bag_ns = self.start_ns + int((now - clock_state['t0']) * self.rate * 1e9)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
        self.clock_publisher.publish(msg)
        clock_state['next'] += 1.0 / self.clock_hz

    def play_once(self, executor=None):
        """Publish every selected message once, timed from now; returns how many were sent."""
        if not self.publishers:
            return 0
        messages = (m for m in self.bag.messages(list(self.publishers))
                    if m.log_time_ns >= self.start_ns)
        first = next(messages, None)  # reads the first chunk before the clock starts
        if first is None:
            return 0
        t0 = time.perf_counter()
        clock_state = {'t0': t0, 'next': t0} if self.clock_publisher else None
        sent = 0
        for m in itertools.chain([first], messages):
            self._wait_until(t0 + (m.log_time_ns - self.start_ns) / 1e9 / self.rate,
                             executor, clock_state)
            if not self.node.context.ok():  # SIGINT/SIGTERM shut rclpy down meanwhile
                raise ExternalShutdownException()
            self.publishers[m.topic].publish(m.data)
            sent += 1
            self.published += 1
        return sent

    def play(self, executor=None, loop=False):
        """Play once, or forever with `loop`; returns messages sent.

        Raises ExternalShutdownException when rclpy is shut down (SIGINT/SIGTERM) meanwhile.
        """
        while True:
            if not self.play_once(executor) or not loop:
                return self.published

