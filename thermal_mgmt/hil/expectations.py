"""The evaluators of a scenario's expectations over a recorded run, pure (arrays in, verdicts out).

A `RunRecord` holds one sample per control step k (time k dt): the solid's temperature T_k at
the command position (and at every position of a resolved plant), the reading the controllers
saw (NaN where no message went out), the pump's flow m_{k+1} of step k, the forwarded command
u_k, the water temperature of step k and the heat flow to the water; the switches of the
controller manager (the step each took effect and why), the messages the recorder lost. Windows
are [start_s, end_s) in run time (end_s -1: the end of the run).

Definitions (each expectation's measured value):
- max_temperature: the largest T_k in the window (K);
- time_above: the time T_k > temperature_k, steps x dt (s);
- std_temperature: the population standard deviation of T_k in the window (K);
- fallback_within: steps from the fault's first step to the first watchdog switch at or after
  it (periods; inf if none);
- switch_flow_step: the largest |u_k - u_{k-1}| at the steps switches took effect (kg/s; 0
  without a switch);
- heat_saving: the reference run's mean heat flow to the water minus this run's, each over its
  last complete lap (kW, as `analyze --reference`);
- no_message_lost: the messages the recorder lost, all topics (count);
- boiling_margin: T_sat(coolant pressure) - the largest water temperature of the run (K).
"""
import math
from dataclasses import dataclass, field

import numpy as np

from thermal_mgmt.hil.verdicts import Verdict
from thermal_mgmt.model.physics import saturation_temperature_k


@dataclass
class RunRecord:
    """One recorded run as arrays (see the module docstring)."""

    dt_s: float
    temperature_k: np.ndarray
    flow_kg_s: np.ndarray
    command_kg_s: np.ndarray = None
    sensor_k: np.ndarray = None
    water_temperature_k: np.ndarray = None
    heat_flow_w: np.ndarray = None
    positions_k: dict = field(default_factory=dict)
    switches: list = field(default_factory=list)   # [{'step', 'active', 'reason'}]
    messages_lost: dict = field(default_factory=dict)
    steps_per_lap: int = None
    coolant_pressure_pa: float = None
    fault_steps: dict = field(default_factory=dict)  # fault index -> first step (recorded)

    @property
    def steps(self):
        """Steps recorded."""
        return int(self.temperature_k.size)

    @property
    def time_s(self):
        """The time of every step, s (k dt)."""
        return np.arange(self.steps) * self.dt_s


def _window(record, params):
    start = int(math.ceil(params.get('start_s', 0.0) / record.dt_s - 1e-9))
    end_s = params.get('end_s', -1.0)
    end = record.steps if end_s == -1.0 else int(math.ceil(end_s / record.dt_s - 1e-9))
    return slice(start, min(end, record.steps))


def _series(record, params):
    position = params.get('position') or ''
    if not position or (position == 'head' and position not in record.positions_k):
        values = record.temperature_k
    elif position in record.positions_k:
        values = record.positions_k[position]
    else:
        raise ValueError(f'position "{position}" is not recorded (recorded: head'
                         + ''.join(f', {p}' for p in record.positions_k) + ')')
    return values[_window(record, params)]


def max_temperature(record, params, reference=None):
    """Largest T_k in the window, K."""
    return float(np.max(_series(record, params)))


def time_above(record, params, reference=None):
    """Time above temperature_k in the window, s."""
    return float(np.count_nonzero(_series(record, params) > params['temperature_k'])
                 * record.dt_s)


def std_temperature(record, params, reference=None):
    """Population std of T_k in the window, K."""
    return float(np.std(_series(record, params)))


def fallback_within(record, params, reference=None):
    """Periods from the fault's first step to the watchdog's switch (inf if none)."""
    first = record.fault_steps.get(params['fault'])
    if first is None:
        return math.inf
    steps = [s['step'] for s in record.switches
             if str(s.get('reason', '')).startswith('watchdog') and s['step'] >= first]
    return float(min(steps) - first) if steps else math.inf


def switch_flow_step(record, params, reference=None):
    """Largest |u_k - u_{k-1}| at the switch steps, kg/s (0 without a switch)."""
    u = record.command_kg_s
    steps = [s['step'] for s in record.switches if 0 < s['step'] < (0 if u is None else u.size)]
    return max((abs(float(u[k] - u[k - 1])) for k in steps), default=0.0)


def _last_lap_heat_kw(record):
    spl = int(record.steps_per_lap or record.steps)
    laps = record.heat_flow_w.size // spl
    if laps < 1:
        raise ValueError('less than one lap recorded')
    return float(np.mean(record.heat_flow_w[(laps - 1) * spl:laps * spl])) / 1e3


def heat_saving(record, params, reference=None):
    """Mean heat flow of the reference's last lap minus this run's, kW."""
    if reference is None:
        raise ValueError('no reference run')
    return _last_lap_heat_kw(reference) - _last_lap_heat_kw(record)


def no_message_lost(record, params, reference=None):
    """Messages the recorder lost, every topic."""
    return float(sum(record.messages_lost.values()))


def boiling_margin(record, params, reference=None):
    """T_sat(coolant pressure) - max water temperature, K."""
    if record.water_temperature_k is None or not record.water_temperature_k.size \
            or record.coolant_pressure_pa is None:
        raise ValueError('the run recorded no water temperature: no boiling margin')
    return float(saturation_temperature_k(record.coolant_pressure_pa)
                 - np.max(record.water_temperature_k))


EVALUATORS = {'max_temperature': max_temperature, 'time_above': time_above,
              'std_temperature': std_temperature, 'fallback_within': fallback_within,
              'switch_flow_step': switch_flow_step, 'heat_saving': heat_saving,
              'no_message_lost': no_message_lost, 'boiling_margin': boiling_margin}


def evaluate(expectation, record, reference=None):
    """The Verdict of one `schema.Expectation` on a RunRecord."""
    try:
        measured = EVALUATORS[expectation.kind](record, expectation.params, reference)
    except ValueError as exc:
        return Verdict(expectation.name, expectation.kind, None, expectation.limit,
                       expectation.unit, expectation.sense, False, str(exc))
    return Verdict.compare(expectation.name, expectation.kind, measured, expectation.limit,
                           expectation.unit, expectation.sense)
