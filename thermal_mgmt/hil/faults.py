"""Fault injectors, pure: each sits where the real fault would be, and the graph's nodes host them.

The nodes build them from their `hil_faults` parameter (JSON: a list of `schema.Fault.to_dict`)
with `injectors(faults_json, dt_s)` and call them once per step k:

- `SensorFaults.read(k, value_k)` (engine_plant, between the solid's temperature and the
  message the controllers see): the reading, or None for no message;
- `PumpFaults.step(k, flow, command, dt_s, time_constant_s, min, max)` (pump_actuator, in place
  of `physics.pump_step`): the flow m_{k+1};
- `ControllerFaults.action(k)` (the controller under test): PASS, SILENT, KILL or a command;
- `TopicFaults.publish(n, msg)` (every node, on its publishers of the faulted topic): the message
  to send for its n-th message, or None.

A fault acts on the steps k with start_s <= k dt < end_s (`window_steps`, the first step is the
one `control.schedule.switch_step` gives a switch at start_s). Faults of one host apply in file
order, each to the output of the one before. `events(k)` of every injector gives the fault
windows that start or end at step k, for the bag (`/hil/fault_events`).
"""
import json
import math
from collections import deque

import numpy as np

from thermal_mgmt.control.schedule import switch_step
from thermal_mgmt.model import physics

PASS, SILENT, KILL = 'pass', 'silent', 'kill'


def window_steps(fault, dt_s):
    """(first step, end step (exclusive; None: none)) of a fault dict's window."""
    end = fault.get('end_s')
    return switch_step(fault['start_s'], dt_s), None if end is None else switch_step(end, dt_s)


def delay_steps(delay_s, dt_s):
    """A delay in whole periods."""
    return int(round(delay_s / dt_s))


class _Window:
    """A fault's window in steps and its start/end events."""

    def __init__(self, fault, dt_s):
        self.fault = fault
        self.first, self.end = window_steps(fault, dt_s)

    def active(self, k):
        return k >= self.first and (self.end is None or k < self.end)

    def event(self, k):
        """'start' or 'end' if the window starts or ends at step k, else None."""
        if k == self.first:
            return 'start'
        if self.end is not None and k == self.end:
            return 'end'
        return None


class _Injector:
    def __init__(self, faults, dt_s):
        self.dt_s = dt_s
        self.windows = [_Window(f, dt_s) for f in faults]

    def _histories(self, kind):
        """Per fault: a deque of its last d + 1 inputs if it is a delay of `kind`, else None.

        A delay needs the inputs from before its start, so they are kept from step 0.
        """
        return [deque(maxlen=delay_steps(w.fault['delay_s'], self.dt_s) + 1)
                if w.fault['kind'] == kind else None for w in self.windows]

    def __bool__(self):
        return bool(self.windows)

    def events(self, k):
        """[{fault, kind, name, event, step, time_s}] of the windows starting or ending at k."""
        out = []
        for w in self.windows:
            event = w.event(k)
            if event:
                out.append({'fault': w.fault['index'], 'kind': w.fault['kind'],
                            'name': w.fault['name'], 'event': event, 'step': k,
                            'time_s': k * self.dt_s})
        return out


class SensorFaults(_Injector):
    """stuck, offset, drift, noise, dropout, delay, quantisation of the temperature reading."""

    def __init__(self, faults, dt_s):
        super().__init__(faults, dt_s)
        self._held = [None] * len(self.windows)
        self._rng = [np.random.default_rng(w.fault.get('seed', 0)) for w in self.windows]
        self._history = self._histories('sensor_delay')

    def read(self, k, value):
        """The reading of step k from the sensor's value (None: no message this step)."""
        for i, w in enumerate(self.windows):
            if value is None:
                return None
            history = self._history[i]
            if history is not None:
                history.append(value)
            if not w.active(k):
                continue
            kind = w.fault['kind']
            if kind == 'sensor_stuck':
                if self._held[i] is None:
                    self._held[i] = value
                value = self._held[i]
            elif kind == 'sensor_offset':
                value = value + w.fault['offset_k']
            elif kind == 'sensor_drift':
                value = value + w.fault['rate_k_s'] * (k - w.first) * self.dt_s
            elif kind == 'sensor_noise':
                value = value + w.fault['sigma_k'] * float(self._rng[i].standard_normal())
            elif kind == 'sensor_dropout':
                value = None
            elif kind == 'sensor_delay':
                value = history[0]      # d steps ago (the oldest kept, early in the run)
            elif kind == 'sensor_quantisation':
                value = round(value / w.fault['step_k']) * w.fault['step_k']
        return value


class PumpFaults(_Injector):
    """Reduced maximum flow, stuck at a flow, added dead time, failure to zero."""

    def __init__(self, faults, dt_s):
        super().__init__(faults, dt_s)
        self._held = [None] * len(self.windows)
        self._commands = self._histories('pump_dead_time')

    def step(self, k, flow, command, dt_s, time_constant_s, min_flow, max_flow):
        """m_{k+1} from m_k and the command u_k (physics.pump_step with the faults)."""
        stuck = None
        for i, w in enumerate(self.windows):
            commands = self._commands[i]
            if commands is not None:
                commands.append(command)
            if not w.active(k):
                continue
            kind = w.fault['kind']
            if kind == 'pump_max_flow':
                max_flow = min(max_flow, w.fault['max_flow_kg_s'])
                min_flow = min(min_flow, max_flow)
            elif kind == 'pump_dead_time':
                command = commands[0]
            elif kind == 'pump_failure':
                command, min_flow = 0.0, 0.0
            elif kind == 'pump_stuck':
                if self._held[i] is None:
                    given = w.fault['flow_kg_s']
                    self._held[i] = flow if given < 0 else given
                stuck = self._held[i]
        if stuck is not None:
            return stuck
        return physics.pump_step(flow, command, dt_s, time_constant_s, min_flow, max_flow)


class ControllerFaults(_Injector):
    """killed, silent, NaN or out-of-range commands of the controller under test."""

    def action(self, k):
        """PASS, SILENT (publish nothing), KILL (end the process) or the command to send."""
        result = PASS
        for w in self.windows:
            if not w.active(k):
                continue
            kind = w.fault['kind']
            if kind == 'controller_kill':
                return KILL
            if kind == 'controller_silent':
                result = SILENT
            elif result != SILENT:
                result = math.nan if kind == 'controller_nan' else w.fault['command_kg_s']
        return result


class TopicFaults(_Injector):
    """A topic's messages lost or delayed (by whole messages: one per step on the ring)."""

    def __init__(self, faults, dt_s, copy):
        super().__init__(faults, dt_s)
        self._copy = copy
        self._history = self._histories('topic_delay')

    def publish(self, n, msg):
        """The message to send as the topic's n-th (None: lost)."""
        for i, w in enumerate(self.windows):
            if msg is None:
                return None
            history = self._history[i]
            if history is not None:
                history.append(self._copy(msg))   # publishers reuse their message objects
            if not w.active(n):
                continue
            msg = None if w.fault['kind'] == 'topic_lost' else history[0]
        return msg


def parse_faults(text):
    """The fault dicts of a `hil_faults` parameter (JSON list; '' for none)."""
    if not text:
        return []
    faults = json.loads(text)
    if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
        raise ValueError('hil_faults: a JSON list of fault objects')
    return faults


def injectors(text, dt_s, copy=None):
    """{host: injector} of a node's `hil_faults` (only hosts with faults; topics by name)."""
    from thermal_mgmt.hil.schema import FAULT_KINDS
    by_host = {}
    for fault in parse_faults(text):
        by_host.setdefault(FAULT_KINDS[fault['kind']][0], []).append(fault)
    out = {}
    for host, cls in (('sensor', SensorFaults), ('pump', PumpFaults),
                      ('controller', ControllerFaults)):
        if by_host.get(host):
            out[host] = cls(by_host[host], dt_s)
    topics = {}
    for fault in by_host.get('topic', ()):
        topics.setdefault(fault['topic'], []).append(fault)
    out['topics'] = {name: TopicFaults(faults, dt_s, copy) for name, faults in topics.items()}
    return out
