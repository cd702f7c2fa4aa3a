"""Switch schedules and the handover of a PID candidate: the same rules offline and in the graph.

Time line: step k of a run is at t_k = k dt from the run's start (laps included). At step k the
plant gives T_k; every candidate computes its answer to step k; the active candidate's answer is
the applied command u_k (the pump executes it over the step). Before the first step the pump
runs at m_0 (`ModelConfig.initial_flow_kg_s`): u_{-1} = m_0.

Schedule (`SwitchSchedule`): an initial strategy and switches TIME:STRATEGY. A switch at TIME
takes effect at step k_s = the first step with t_k >= TIME (TIME/dt rounded up, 1e-9 of a step
tolerance): u_{k_s} is the incoming strategy's answer, u_{k_s - 1} still the outgoing one's.
Switch times increase strictly and no two fall on the same step; a switch at TIME 0 replaces the
initial strategy.

Handover of a PID candidate (`PidCandidate.step`, the rules of `model.pid.Pid`):
- active from step 0: `Pid.start(start_bias)` then `update` every step;
- inactive at step k: `Pid.track(u_{k-1}, ...)` (it answers u_{k-1}, which is not applied);
- first active step k_s after being inactive: `Pid.take_over(u_{k_s - 1}, ...)`, then `update`.
So the incoming PID's first command is u_{k_s - 1} plus the change of its own terms over one
step: P, I, D and FF are each continuous through the switch. Stateless candidates (mechanical,
feedforward) answer with their law at every step whether active or not.
"""
import math
from dataclasses import dataclass

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.pid import Pid, start_bias


@dataclass(frozen=True)
class Switch:
    """A switch to `strategy` at `time_s` from the run's start."""

    time_s: float
    strategy: str


def parse_switch(text, strategies):
    """'TIME:STRATEGY' (TIME in s from the run's start) -> Switch; UserError on bad input."""
    time_text, sep, strategy = str(text).partition(':')
    if not sep:
        raise UserError(f'--switch "{text}": expected TIME:STRATEGY, e.g. 20.5:pid')
    try:
        time_s = float(time_text)
    except ValueError:
        time_s = math.nan
    if not math.isfinite(time_s) or time_s < 0:
        raise UserError(f'--switch "{text}": TIME must be a number of seconds >= 0')
    if strategy not in strategies:
        raise UserError(f'--switch "{text}": unknown strategy "{strategy}" '
                        f'(allowed: {", ".join(strategies)})')
    return Switch(time_s, strategy)


def switch_step(time_s, dt_s):
    """The step a switch at time_s takes effect: the first k with k dt >= time_s."""
    return max(0, math.ceil(time_s / dt_s - 1e-9))


class SwitchSchedule:
    """Which strategy answers each step: `initial`, then each switch from its effective step."""

    def __init__(self, initial, switches, dt_s, steps=None):
        self.initial = initial
        self.switches = tuple(sorted(switches, key=lambda s: s.time_s))
        self.dt_s = float(dt_s)
        changes = []
        for switch in self.switches:
            step = switch_step(switch.time_s, self.dt_s)
            if changes and step <= changes[-1][0]:
                raise UserError(f'--switch {switch.time_s:g}:{switch.strategy}: falls on the '
                                f'step of the previous switch (steps of {self.dt_s:g} s)')
            if steps is not None and step >= steps:
                raise UserError(f'--switch {switch.time_s:g}:{switch.strategy}: after the end '
                                f'of the run ({steps * self.dt_s:g} s)')
            changes.append((step, switch.strategy))
        #: (effective step, strategy) of every switch, in order.
        self.changes = tuple(changes)

    @property
    def strategies(self):
        """Every strategy the schedule uses, initial first, without repeats."""
        names = [self.initial] + [s for _, s in self.changes]
        return tuple(dict.fromkeys(names))

    def active(self, step):
        """The strategy whose answer is applied at `step`."""
        name = self.initial
        for first, strategy in self.changes:
            if step < first:
                break
            name = strategy
        return name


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
