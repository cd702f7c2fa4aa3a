"""Switch schedules: which strategy answers each step, the same rules offline and in the graph.

Time line: step k of a run is at t_k = k dt from the run's start (laps included). At step k the
plant gives T_k; every candidate computes its answer to step k; the active candidate's answer is
the applied command u_k (the pump executes it over the step).

Schedule (`SwitchSchedule`): an initial strategy and switches TIME:STRATEGY. A switch at TIME
takes effect at step k_s = the first step with t_k >= TIME (TIME/dt rounded up, 1e-9 of a step
tolerance): u_{k_s} is the incoming strategy's answer, u_{k_s - 1} still the outgoing one's.
Switch times increase strictly and no two fall on the same step; a switch at TIME 0 replaces the
initial strategy.

In the graph the schedule travels as the `switch_schedule` node parameter 'STEP:NAME,...'
(`schedule_parameter` / `parse_schedule`), and `active_at` answers for every step alike in the
manager, the PID candidates and `simulate --switch`. How a PID candidate hands over at a switch
is the model's (`model.switching.PidCandidate`).
"""
import math
from dataclasses import dataclass

from thermal_mgmt.errors import UserError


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


def active_at(step, initial, changes):
    """The strategy active at `step` under ((effective step, name), ...) from `initial`."""
    name = initial
    for first, strategy in changes:
        if step < first:
            break
        name = strategy
    return name


def parse_schedule(text):
    """The `switch_schedule` parameter 'STEP:NAME,...' -> ((step, name), ...); ValueError."""
    out = []
    for item in filter(None, (part.strip() for part in text.split(','))):
        step, _, name = item.partition(':')
        if not (step.isdigit() and name):
            raise ValueError(f'switch_schedule "{item}": expected STEP:NAME')
        out.append((int(step), name))
    if [k for k, _ in out] != sorted({k for k, _ in out}):
        raise ValueError('switch_schedule: steps must increase')
    return tuple(out)


def schedule_parameter(changes):
    """((step, name), ...) -> the `switch_schedule` parameter 'STEP:NAME,...' ('' for none)."""
    return ','.join(f'{k}:{name}' for k, name in changes)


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
        return active_at(step, self.initial, self.changes)
