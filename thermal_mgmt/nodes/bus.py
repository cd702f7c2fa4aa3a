"""Lock-step messages between the nodes of one process, delivered without the middleware.

A lock-step step is a chain of about a dozen deliveries (plant -> controllers -> manager ->
pump -> plant); through the middleware each costs the executor's wait, a take and a callback
from C++ into Python, more than the nodes' own work on it, even with every node in one process.
Like rclcpp's intra-process communication, a topic whose every publisher runs in this process
(the plan knows: `GraphPlan.delivered_in_launcher`) is delivered here: a subscription of this
process registers with the bus instead of the middleware, and each message its publishers send
(`nodes.tap`, serialised once) is queued for it as the same bytes. The publishers still write to
the middleware while a reader there matched, so a subscriber in another process (a viewer,
`topic echo`, a recorder elsewhere) sees every message as before.

Deliveries never nest: a callback that publishes only queues, and the queue is run by a task
of the process's executor (`EventsExecutor.create_task`), one callback after another in the
order they were published, so each node sees its inputs as the middleware would give them, in
publish order, one callback at a time. A task gives the executor back after `SLICE_S` (timers,
services, the launcher's progress and signals run between slices) and queues its successor.
An exception in a callback ends the drain and is raised where the executor is spun
(`raise_pending`): an exception inside an EventsExecutor task would abort the process.
"""
import collections
import time

# a drain hands the executor back after this long (s): timers and services wait at most this
SLICE_S = 0.002

_SUBSCRIBERS = {}     # topic -> list of callbacks(bytes) of this process
_TOPICS = frozenset()
_executor = None
_queue = collections.deque()
_scheduled = False
_pending = None       # the exception a callback raised, until raise_pending


class Subscription:
    """A subscription delivered by the bus (what `create_subscription` returns for it)."""

    def __init__(self, topic, callback):
        self.topic_name = topic
        self.callback = callback

    def destroy(self):
        """Deliver nothing more to this subscription."""
        callbacks = subscribers(self.topic_name)
        if self.callback in callbacks:
            callbacks.remove(self.callback)


def enable(topics, executor):
    """Deliver `topics` in this process from now on, drained by tasks of `executor`."""
    global _TOPICS, _executor
    _TOPICS = frozenset(topics)
    _executor = executor


def disable():
    """Back to the middleware for every topic (nothing queued is delivered)."""
    global _TOPICS, _executor, _scheduled, _pending
    _TOPICS, _executor, _scheduled, _pending = frozenset(), None, False, None
    _SUBSCRIBERS.clear()
    _queue.clear()


def delivers(topic):
    """Whether a subscription of `topic` in this process is the bus's."""
    return topic in _TOPICS


def subscribe(topic, callback):
    """Register `callback(bytes)` for `topic` (a topic the bus `delivers`)."""
    subscribers(topic).append(callback)
    return Subscription(topic, callback)


def subscribers(topic):
    """The live list of `topic`'s bus callbacks (empty while none; filled as they subscribe)."""
    return _SUBSCRIBERS.setdefault(topic, [])


def deliver(callbacks, data):
    """Queue `data` for each of `callbacks` (a `subscribers` list); a drain runs them."""
    global _scheduled
    for callback in callbacks:
        _queue.append((callback, data))
    if not _scheduled and _executor is not None:
        _scheduled = True
        _executor.create_task(_drain)


def _drain():
    global _scheduled, _pending
    deadline = time.perf_counter() + SLICE_S
    pop, clock = _queue.popleft, time.perf_counter
    try:
        while _queue:
            callback, data = pop()
            callback(data)
            if clock() > deadline:
                break
    except BaseException as exc:  # noqa: BLE001 - raised again by raise_pending
        _pending = exc
        _queue.clear()
    if _queue and _pending is None:
        _executor.create_task(_drain)
    else:
        _scheduled = False


def raise_pending():
    """Raise what a bus callback raised (call after each spin of the executor)."""
    global _pending
    if _pending is not None:
        exc, _pending = _pending, None
        raise exc
