"""The plant's watch over the pump's answers: a pump (or its host) lost, and back.

In real time the plant steps on its own clock whether the pump answered or not. No pump answer
for FLOW_LOST_PERIODS consecutive periods -> the pump is lost; the plant then steps with the
flow the pump's fail-safe drives (its maximum) until the pump's answers come back. The
engine_plant node wraps it; the launcher reports the loss (graph/split.py).
"""

# periods without a pump answer before the plant takes the pump as lost (250 ms): well above the
# pump's own command timeout (6 periods) and the longest stalls of a loaded machine (about
# 100 ms, docs/realtime.md), so a late answer is not taken for a lost host
FLOW_LOST_PERIODS = 25


class FlowWatch:
    """Consecutive periods without a pump answer (real time); lost after `lost_periods`.

    `tick(answered)` once per closed period returns 'lost' or 'back' when the state changes,
    else None; `flow(latest)` is the flow to step with: `fail_safe_flow` while lost.
    """

    def __init__(self, lost_periods=FLOW_LOST_PERIODS, fail_safe_flow=None):
        self.lost_periods = lost_periods
        self.fail_safe_flow = fail_safe_flow
        self.silent = 0
        self.lost = False
        self.lost_count = 0

    def tick(self, answered):
        """Count one period; the state change ('lost', 'back') or None."""
        if answered:
            self.silent = 0
            if self.lost:
                self.lost = False
                return 'back'
            return None
        self.silent += 1
        if not self.lost and self.silent >= self.lost_periods:
            self.lost = True
            self.lost_count += 1
            return 'lost'
        return None

    def flow(self, latest):
        """The flow of this step: the latest answer, or the fail-safe flow while lost."""
        return self.fail_safe_flow if self.lost and self.fail_safe_flow is not None else latest
