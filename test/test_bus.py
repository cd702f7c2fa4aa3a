"""The process's bus (nodes.bus): lock-step deliveries without the middleware, on a real executor.

What the lock-step graph relies on: every message reaches each subscriber of the process once,
in publish order, one callback at a time (a callback that publishes never runs another inside
it); the executor gets its turn while a chain of deliveries goes on; a callback's exception is
raised where the executor is spun; and a subscriber in the middleware (another process, a
viewer) still gets every message.
"""
import time

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def executor():
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from thermal_mgmt.nodes import bus
    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    ex = EventsExecutor(context=context)
    yield ex
    bus.disable()
    ex.shutdown()
    rclpy.shutdown(context=context)


def _spin_until(ex, condition, timeout_s=10.0):
    from thermal_mgmt.nodes import bus
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, 'condition not met in time'
        ex.spin_once(timeout_sec=0.01)
        bus.raise_pending()


def test_publish_order_and_no_nesting(executor):
    from thermal_mgmt.nodes import bus
    bus.enable({'/a', '/b'}, executor)
    log, depth = [], [0]
    b_subs = bus.subscribers('/b')

    def on_a(data):
        depth[0] += 1
        assert depth[0] == 1, 'a delivery ran inside another'
        log.append(('a', data))
        bus.deliver(b_subs, data + b'1')   # queued behind what was published before
        bus.deliver(b_subs, data + b'2')
        log.append(('a-done', data))
        depth[0] -= 1

    def on_b(name):
        def cb(data):
            depth[0] += 1
            assert depth[0] == 1, 'a delivery ran inside another'
            log.append((name, data))
            depth[0] -= 1
        return cb

    bus.subscribe('/a', on_a)
    bus.subscribe('/b', on_b('b1'))
    bus.subscribe('/b', on_b('b2'))
    a_subs = bus.subscribers('/a')
    bus.deliver(a_subs, b'x')
    bus.deliver(a_subs, b'y')
    assert log == []       # nothing runs inside the publishing call
    _spin_until(executor, lambda: len(log) == 12)
    assert log == [('a', b'x'), ('a-done', b'x'), ('a', b'y'), ('a-done', b'y'),
                   ('b1', b'x1'), ('b2', b'x1'), ('b1', b'x2'), ('b2', b'x2'),
                   ('b1', b'y1'), ('b2', b'y1'), ('b1', b'y2'), ('b2', b'y2')]


def test_a_long_chain_gives_the_executor_its_turns(executor):
    from thermal_mgmt.nodes import bus
    bus.enable({'/ring'}, executor)
    ring = bus.subscribers('/ring')
    log = []
    links = 200        # each link busy 0.1 ms: 20 ms in all, ten times the slice

    def link(data):
        n = int(data)
        log.append(n)
        if n == 0:
            executor.create_task(lambda: log.append('other'))
        until = time.perf_counter() + 1e-4
        while time.perf_counter() < until:
            pass
        if n + 1 < links:
            bus.deliver(ring, str(n + 1).encode())

    bus.subscribe('/ring', link)
    bus.deliver(ring, b'0')
    _spin_until(executor, lambda: len(log) == links + 1)
    at = log.index('other')
    # the other task ran after the first slice, long before the chain's end
    assert 0 < at < links // 2, at
    assert [n for n in log if n != 'other'] == list(range(links))


def test_an_exception_is_raised_where_the_executor_spins(executor):
    from thermal_mgmt.nodes import bus
    bus.enable({'/t'}, executor)
    seen = []

    def bad(data):
        seen.append(data)
        raise ValueError(f'bad message {data!r}')

    bus.subscribe('/t', bad)
    bus.deliver(bus.subscribers('/t'), b'1')
    bus.deliver(bus.subscribers('/t'), b'2')
    with pytest.raises(ValueError, match="bad message b'1'"):
        _spin_until(executor, lambda: False, timeout_s=5.0)
    assert seen == [b'1']     # the drain stopped at the exception; the rest is dropped
    executor.spin_once(timeout_sec=0.05)
    bus.raise_pending()       # raised once


def test_graph_nodes_use_the_bus_and_the_middleware_still_sees_every_message(executor):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from thermal_mgmt.nodes import bus
    from thermal_mgmt.nodes.graph_node import GraphNode
    from thermal_mgmt.nodes.qos import LOCKSTEP_DATA_QOS
    topic = '/bus_test/value'
    bus.enable({topic}, executor)
    context = executor.context
    sender = GraphNode('bus_sender', model=False, context=context)
    receiver = GraphNode('bus_receiver', model=False, context=context)
    observer = rclpy.create_node('bus_observer', context=context)
    local, remote = [], []
    sub = receiver.create_subscription(Float64, topic, lambda m: local.append(m.data),
                                       LOCKSTEP_DATA_QOS)
    assert isinstance(sub, bus.Subscription)        # not the middleware's
    assert not [s for s in receiver.subscriptions if s.topic_name == topic]
    observer.create_subscription(Float64, topic, lambda m: remote.append(m.data), QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    pub = sender.create_publisher(Float64, topic, LOCKSTEP_DATA_QOS)
    for node in (sender, receiver, observer):
        executor.add_node(node)
    _spin_until(executor, lambda: pub.get_subscription_count() == 1)   # the observer only
    values = [float(i) * 0.5 for i in range(100)]
    for v in values:
        pub.publish(Float64(data=v))
    _spin_until(executor, lambda: len(local) == len(values) and len(remote) == len(values))
    assert local == values and remote == values
    sub.destroy()
    pub.publish(Float64(data=-1.0))
    _spin_until(executor, lambda: len(remote) == len(values) + 1)
    assert local == values    # a destroyed bus subscription gets nothing more
    for node in (sender, receiver, observer):
        node.destroy_node()


def test_a_destroyed_publisher_leaves_its_topic_to_the_next_graph(executor):
    """A process that runs one graph after another: the recorder claims the second's topics."""
    from std_msgs.msg import Float64

    from thermal_mgmt.nodes import tap
    from thermal_mgmt.nodes.graph_node import GraphNode
    from thermal_mgmt.nodes.qos import LOCKSTEP_DATA_QOS
    topic = '/bus_test/claimed'
    for _ in range(2):
        nodes = [GraphNode(f'tap_test_{i}', model=False, context=executor.context)
                 for i in range(2)]
        for node in nodes:
            node.create_publisher(Float64, topic, LOCKSTEP_DATA_QOS)
        assert tap.publisher_count(topic) == 2 and tap.claimable(topic, 2)
        for node in nodes:
            node.destroy_node()
        assert tap.publisher_count(topic) == 0
