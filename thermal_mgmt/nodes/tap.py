"""Messages handed to a recorder in the same process, without a middleware subscription.

A recorder that runs in the process of every publisher of a topic (the lock-step graph in one
process) need not subscribe to it: a subscription costs one more delivery and one take per
message, a fifth of a lock-step step. The graph's publishers (`GraphNode.create_publisher`)
are wrapped here: each message is serialised once, by `bag.cdr`'s encoders where the type has
a fixed layout (a third of rclpy's conversion and serialisation), and published as those bytes
(`Publisher.publish` of serialised data), so every subscriber, in this process or another,
receives what it did before; once a recorder has claimed the topic, it gets (system time ns,
topic, the same bytes) too. Other types are published as before while no recorder claims them.

A topic is the recorder's to claim (`claimable`) when the graph's count of its publishers is
the count of wrapped publishers in this process; the recorder subscribes as before when a
publisher elsewhere appears (`RecorderNode.discover`). A transient-local publisher keeps its
last `depth` messages here as the middleware does for a late subscriber, and a claim hands them
over first. A topic the bus delivers in this process (`nodes.bus`) goes to its subscribers
here as the same bytes too, and to the middleware only while a reader there matched.
"""
import collections
import time

from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message

from thermal_mgmt.bag import cdr
from thermal_mgmt.nodes import bus

_TAPS = {}    # topic -> _Tap of this process


class _Tap:
    """The wrapped publishers of one topic and the recorder's sink, if claimed."""

    def __init__(self, topic):
        self.topic = topic
        self.publishers = 0
        self.sink = None            # list.append of the claiming recorder
        self.kept = None            # transient local: (time ns, topic, bytes) of the last ones

    def keep(self, depth):
        if self.kept is None or self.kept.maxlen < depth:
            self.kept = collections.deque(self.kept or (), maxlen=max(depth, 1))


def wrap(publisher):
    """Make `publisher` hand its messages to a claiming recorder; returns it."""
    topic = publisher.topic_name
    tap = _TAPS.get(topic)
    if tap is None:
        tap = _TAPS[topic] = _Tap(topic)
    tap.publishers += 1
    qos = publisher.qos_profile
    latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    if latched:
        tap.keep(qos.depth)
    plain = publisher.publish
    now_ns = time.time_ns
    encode = cdr.encoder(publisher.msg_type)
    on_bus = bus.delivers(topic) and not latched
    send = plain
    if on_bus:
        # this process's subscribers get the bytes from the bus; the middleware only while a
        # reader there matched (a write that no one reads costs twice a count of the readers)
        local, deliver, matched = bus.subscribers(topic), bus.deliver, \
            publisher.get_subscription_count

        def send(data):
            if matched():
                plain(data)
            if local:
                deliver(local, data)

    def publish(msg):
        sink = tap.sink
        if encode is not None and not isinstance(msg, bytes):
            data = encode(msg)
        elif sink is None and not latched and not on_bus:
            plain(msg)
            return
        else:
            data = msg if isinstance(msg, bytes) else serialize_message(msg)
        if sink is None and not latched:
            send(data)
            return
        item = (now_ns(), topic, data)
        if latched:
            tap.kept.append(item)
        if sink is not None:
            sink(item)
        send(data)

    publisher.publish = publish
    return publisher


def unwrap(publisher):
    """`publisher` (wrapped) is destroyed: the topic counts one wrapped publisher fewer.

    A process that runs one graph after another (a script, a test, a benchmark) then finds a
    topic claimable again when the next graph's publishers are all its own.
    """
    tap = _TAPS.get(publisher.topic_name)
    if tap is None or tap.publishers == 0:
        return
    tap.publishers -= 1
    if tap.publishers == 0:
        del _TAPS[publisher.topic_name]


def claimable(topic, publishers):
    """Whether the `publishers` the graph knows of `topic` are all wrapped in this process."""
    tap = _TAPS.get(topic)
    return tap is not None and tap.sink is None and publishers == tap.publishers > 0


def publisher_count(topic):
    """Wrapped publishers of `topic` in this process."""
    tap = _TAPS.get(topic)
    return tap.publishers if tap is not None else 0


def claim(topic, sink):
    """Send `topic`'s messages to `sink` (list.append of (time ns, topic, bytes)) from now on.

    A transient-local topic's kept messages go to `sink` first.
    """
    tap = _TAPS[topic]
    if tap.kept:
        for item in tap.kept:
            sink(item)
    tap.sink = sink


def release(topic):
    """Stop sending `topic` to its recorder."""
    tap = _TAPS.get(topic)
    if tap is not None:
        tap.sink = None
