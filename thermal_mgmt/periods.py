"""Overrun accounting of a periodic activity, as ros2_control counts it: missed and late periods.

Pure (no ROS import). A node calls `observe(slot_ns, now_ns)` when its step ran at `now_ns` for
the step scheduled at `slot_ns` (the plant: its timer's slot), or `tick(now_ns)` when its steps
follow upstream messages (the next step is due one period after the previous one ran).

- missed: periods in which the step did not run at all (a gap of n periods between two steps
  is n - 1 missed periods; gaps under 1.5 periods count none);
- late: steps that ran more than `late_ns` (default a tenth of the period) after their slot;
- worst_late_ms: the largest lateness seen (0 when never late).
"""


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
