"""Overrun accounting of a periodic activity (missed and late periods, as ros2_control), jitter.

Pure (no ROS import). A node calls `observe(slot_ns, now_ns)` when its step ran at `now_ns` for
the step scheduled at `slot_ns` (the plant: its timer's slot), or `tick(now_ns)` when its steps
follow upstream messages (the next step is due one period after the previous one ran).

- missed: periods in which the step did not run at all (a gap of n periods between two steps
  is n - 1 missed periods; gaps under 1.5 periods count none);
- late: steps that ran more than `late_ns` (default a tenth of the period) after their slot;
- worst_late_ms: the largest lateness seen (0 when never late).

JitterHistogram keeps a node's period deviations in constant memory for their p50/p99/max.
"""
import math


class PeriodCounter:
    """Missed and late periods of one node's steps, and the worst lateness."""

    def __init__(self, period_ns, late_ns=None):
        if not period_ns > 0:
            raise ValueError(f'period must be > 0 ns, got {period_ns}')
        self.period_ns = int(period_ns)
        self.late_ns = int(late_ns if late_ns is not None else period_ns // 10)
        self.steps = 0
        self.missed = 0
        self.late = 0
        self.worst_late_ns = 0
        self._last_slot = None
        self._last_run = None

    def observe(self, slot_ns, now_ns):
        """The step of `slot_ns` ran at `now_ns`."""
        self.steps += 1
        self._lateness(now_ns - slot_ns)
        if self._last_slot is not None:
            self._gap(slot_ns - self._last_slot)
        self._last_slot = slot_ns

    def tick(self, now_ns):
        """A step ran at `now_ns`, due one period after the previous one ran."""
        self.steps += 1
        if self._last_run is not None:
            interval = now_ns - self._last_run
            self._gap(interval)
            self._lateness(interval - self.period_ns)
        self._last_run = now_ns

    def _gap(self, gap_ns):
        if gap_ns > 1.5 * self.period_ns:
            self.missed += int(round(gap_ns / self.period_ns)) - 1

    def _lateness(self, late_ns):
        if late_ns > self.late_ns:
            self.late += 1
        if late_ns > self.worst_late_ns:
            self.worst_late_ns = late_ns

    def values(self):
        """Counts for /diagnostics and the run's report."""
        return {'steps_counted': self.steps, 'missed_periods': self.missed,
                'late_periods': self.late, 'worst_late_ms': self.worst_late_ns / 1e6}


class JitterHistogram:
    """Period deviations |interval - period| of a node's ticks, in constant memory.

    Deviations go into logarithmic bins 1 % wide from 1 us up (smaller ones into the first bin),
    so `values()` gives p50 and p99 to within 1 % of what `numpy.percentile` gives on the full
    list of deviations, and the exact maximum; memory does not grow with the run's length.
    """

    FLOOR_NS = 1_000
    RATIO = 1.01
    BINS = 2_400          # 1 us * 1.01 ** 2400 > 10 ** 4 s: no deviation falls past the last

    def __init__(self, period_ns):
        if not period_ns > 0:
            raise ValueError(f'period must be > 0 ns, got {period_ns}')
        self.period_ns = int(period_ns)
        self.counts = [0] * self.BINS
        self.size = 0
        self.max_ns = 0
        self._last = None
        self._log_ratio = math.log(self.RATIO)

    def tick(self, now_ns):
        """A tick ran at `now_ns` (one deviation per tick after the first)."""
        if self._last is not None:
            self.add(abs(now_ns - self._last - self.period_ns))
        self._last = now_ns

    def add(self, deviation_ns):
        """One deviation, in ns."""
        self.size += 1
        self.max_ns = max(self.max_ns, deviation_ns)
        index = (0 if deviation_ns <= self.FLOOR_NS
                 else int(math.log(deviation_ns / self.FLOOR_NS) / self._log_ratio) + 1)
        self.counts[min(index, self.BINS - 1)] += 1

    def percentile_ns(self, q):
        """The deviation below which `q` % of them lie (bin centre, within 1 %)."""
        if not self.size:
            raise ValueError('no deviations yet')
        rank, seen = q / 100.0 * (self.size - 1), 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen > rank:
                if index == 0:
                    return min(self.FLOOR_NS, self.max_ns)
                low = self.FLOOR_NS * self.RATIO ** (index - 1)
                return min(low * math.sqrt(self.RATIO), self.max_ns)
        return self.max_ns

    def values(self):
        """p50, p99 and max in ms, and the number of periods ({} before 2 deviations)."""
        if self.size < 2:
            return {}
        return {'jitter_p50_ms': self.percentile_ns(50) / 1e6,
                'jitter_p99_ms': self.percentile_ns(99) / 1e6,
                'jitter_max_ms': self.max_ns / 1e6, 'periods': self.size}
