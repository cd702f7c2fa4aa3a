"""Step inputs of a node: lock-step queues (the k-th message is step k) or the latest values."""
from collections import deque


class StepInputs:
    """Inputs of one node: lock-step queues (k-th message = step k) or latest values."""

    def __init__(self, lockstep, names):
        self.lockstep = lockstep
        self._queues = {name: deque() for name in names}
        self.latest = dict.fromkeys(names)
        self.counts = dict.fromkeys(names, 0)

    def put(self, name, value):
        """Store one message's value."""
        self.counts[name] += 1
        self.latest[name] = value
        if self.lockstep:
            self._queues[name].append(value)

    def ready(self, names=None):
        """Lock-step: every named queue holds a value; else: every named input was seen once."""
        names = self._queues if names is None else names
        if self.lockstep:
            return all(self._queues[n] for n in names)
        return all(self.latest[n] is not None for n in names)

    def take(self, names=None):
        """The values of this step (pops the lock-step queues), as a dict."""
        names = list(self._queues if names is None else names)
        if self.lockstep:
            return {n: self._queues[n].popleft() for n in names}
        return {n: self.latest[n] for n in names}

    def feed(self, name, value, trigger, compute):
        """Store a value, then call compute(**values) for every step that is complete.

        Lock-step: each step whose every queue holds a value. Real time: one step per message of
        the `trigger` input, with the latest value of every other input.
        """
        self.put(name, value)
        if self.lockstep:
            while self.ready():
                compute(**self.take())
        elif name == trigger and self.ready():
            compute(**self.take())
