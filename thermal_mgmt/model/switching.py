"""The handover of a PID candidate at a switch: the same rules offline and in the graph.

Which strategy answers which step is the control layer's (`control.schedule`: the time line,
`SwitchSchedule`, TIME:STRATEGY). Before the first step the pump runs at m_0
(`ModelConfig.initial_flow_kg_s`): u_{-1} = m_0.

Handover of a PID candidate (`PidCandidate.step`, the rules of `model.pid.Pid`):
- active from step 0: `Pid.start(start_bias)` then `update` every step;
- inactive at step k: `Pid.track(u_{k-1}, ...)` (it answers u_{k-1}, which is not applied);
- first active step k_s after being inactive: `Pid.take_over(u_{k_s - 1}, ...)`, then `update`.
So the incoming PID's first command is u_{k_s - 1} plus the change of its own terms over one
step: P, I, D and FF are each continuous through the switch. Stateless candidates (mechanical,
feedforward) answer with their law at every step whether active or not.
"""
from thermal_mgmt.model.pid import Pid, start_bias


class PidCandidate:
    """A PID candidate under a schedule: start, tracking and take-over as the module says."""

    def __init__(self, params, min_flow_kg_s, max_flow_kg_s, use_feedforward, initial_flow_kg_s):
        self.pid = Pid(params, min_flow_kg_s, max_flow_kg_s)
        self.use_feedforward = use_feedforward
        self.initial_flow_kg_s = initial_flow_kg_s
        self.was_active = None   # None before the first step
        self.tracking = False

    def step(self, active, applied_previous_kg_s, target_k, temperature_k, dt_s,
             feedforward_kg_s=0.0):
        """The candidate's answer to this step (u_{k-1} echoed while inactive)."""
        ff = feedforward_kg_s if self.use_feedforward else 0.0
        if self.was_active is None and active:
            self.pid.start(start_bias(self.use_feedforward, self.initial_flow_kg_s))
        if not active:
            output = self.pid.track(applied_previous_kg_s, target_k, temperature_k, dt_s, ff)
        elif self.was_active is False:
            output = self.pid.take_over(applied_previous_kg_s, target_k, temperature_k, dt_s, ff)
        else:
            output = self.pid.update(target_k, temperature_k, dt_s, ff)
        self.was_active = active
        self.tracking = not active
        return output

    @property
    def terms(self):
        """(P, I, D, FF) of the last step, kg/s."""
        p, i, d = self.pid.components
        return p, i, d, self.pid.feedforward_kg_s
