"""The controller manager's rules, pure (no ROS): which candidate drives the pump, and when.

The controller_manager node (`nodes/controller_manager.py`) is their ROS wiring.

    rules = SwitchRules(Settings(...), now_s=clock, wall_s=time.monotonic, forward=publish,
                        notify=log_and_publish)
    rules.add('pid', '/controller/pid/flow_command')
    rules.on_command('pid', 1.2)     # a candidate's command: forwarded if it is the active one
    rules.request({'activate': 'ff_pid', 'strict': True})   # the switch service
    rules.watchdog()                 # on the fallback's messages (real time) or a timer

Forwarding: real time and sim time forward the active candidate's command on arrival;
lock-step forwards, for each step k in order, the k-th command of the candidate active at step k,
exactly once (commands are buffered by step, so a switch never skips or repeats a step). A
scheduled switch (`Settings.schedule`, lock-step) makes its candidate active exactly at its step.

Freshness: a candidate is fresh if its last command is at most `timeout_s` old (node clock); in
lock-step if it has answered up to the step the manager waits for, or spoke within
`lockstep_timeout_s` of wall time.

Switch requests: strict (every named candidate must exist, `deactivate` must be the active one,
`activate` must be fresh, else nothing changes) or best effort (an unknown `deactivate` is
ignored; a not-yet-fresh `activate` with timeout > 0 becomes a pending switch, taken as soon as
it is fresh, dropped after the timeout).

Watchdog: the active candidate silent for more than `timeout_s` (lock-step: `lockstep_timeout_s`
of wall time) -> switch to the fallback if it is fresh, else report once (the pump's own
watchdog goes fail-safe). Silence counts only while the fallback goes on answering (a stall of
the whole ring silences every candidate alike), and a check that comes more than a timeout after
the previous one (the manager itself was stalled) defers its verdict and silence counts anew from
it, so commands queued during the stall are seen first.
"""
import math
from collections import OrderedDict
from dataclasses import dataclass

from thermal_mgmt.control import strategies
from thermal_mgmt.control.lockstep import MANAGER_TIMEOUT_S

# commands kept per candidate in lock-step, ahead of the step forwarded next
LOCKSTEP_BUFFER = 200


@dataclass(frozen=True)
class Settings:
    """The manager's parameters (times in s)."""

    active: str = strategies.FALLBACK
    fallback: str = strategies.FALLBACK
    lockstep: bool = False
    timeout_s: float = 0.03          # real time: watchdog_periods * period, node clock
    watchdog_steps: int = 3          # real time: fallback answers that make silence count
    lockstep_timeout_s: float = MANAGER_TIMEOUT_S  # lock-step: silence, wall clock
    schedule: tuple = ()             # lock-step: ((step, candidate), ...) ascending


class Candidate:
    """One candidate controller as the manager sees it."""

    def __init__(self, name, topic, builtin):
        self.name, self.topic, self.builtin = name, topic, builtin
        self.count = 0
        # lock-step: the step its next command answers is count + offset (built-ins answer
        # from step 0; an external one from the step the manager waits for when it first speaks)
        self.offset = 0 if builtin else None
        self.last_value = float('nan')
        self.last_s = None          # node-clock time of the last command
        self.last_wall = None       # wall time of the last command
        self.buffer = OrderedDict()  # lock-step: step index -> command


class SwitchRules:
    """Candidates, the active one, forwarding, switch requests, pending switches, watchdog.

    `now_s()` is the node clock, `wall_s()` a steady clock; `forward(value)` sends a command to
    the pump; `notify(kind, **fields)` reports 'switch' (previous, active, reason), 'watchdog'
    (message) and 'pending_timeout' (name).
    """

    def __init__(self, settings, now_s, wall_s, forward, notify=lambda kind, **fields: None):
        self.settings = settings
        self.lockstep = settings.lockstep
        self.fallback = settings.fallback
        self.active = settings.active
        self._now_s, self._wall_s = now_s, wall_s
        self._send, self._notify = forward, notify
        self.candidates = {}
        self.schedule = list(settings.schedule)
        self.next_step = 0          # lock-step: the step forwarded next
        self.forwarded = 0
        self.switches = 0
        self.watchdog_trips = 0
        self.last_switch = None
        self.pending = None         # (name, wall deadline)
        self.last_forwarded = None
        self.last_forward_wall = wall_s()
        self._last_check = None        # the previous watchdog check (wall s in lock-step)
        self._stall_end = -math.inf    # when the last stalled check came (silence starts anew)
        self._fallback_count_at_active = 0   # fallback commands seen when the active last spoke
        self._tripped = None

    # -- candidates ---------------------------------------------------------------------------
    def add(self, name, topic, builtin=True):
        """Register a candidate (built-in: answers from step 0 in lock-step)."""
        cand = Candidate(name, topic, builtin)
        self.candidates[name] = cand
        return cand

    def is_fresh(self, cand):
        """Whether a candidate's output is recent enough to be forwarded."""
        if cand.last_s is None:
            return False
        if self.lockstep:
            if cand.offset is None or cand.count + cand.offset < self.next_step:
                return self._wall_s() - cand.last_wall <= self.settings.lockstep_timeout_s
            return True
        return self._now_s() - cand.last_s <= self.settings.timeout_s

    def on_command(self, name, value):
        """A command of candidate `name` arrived."""
        cand = self.candidates[name]
        if self._tripped == cand.name:
            self._tripped = None
        cand.last_s = self._now_s()
        cand.last_wall = self._wall_s()
        cand.last_value = value
        if self.lockstep:
            if cand.offset is None:     # external: its first command answers the current step
                cand.offset = self.next_step - cand.count
            index = cand.count + cand.offset
            cand.count += 1
            if index >= self.next_step:
                cand.buffer[index] = value
                while len(cand.buffer) > LOCKSTEP_BUFFER:
                    cand.buffer.popitem(last=False)
            self._check_pending()
            self._forward_lockstep()
        else:
            cand.count += 1
            forwarded = self.forwarded
            self._check_pending()
            if cand.name == self.active:
                self._mark_active_spoke()
                if self.forwarded == forwarded:   # a pending switch taken now sent it already
                    self._forward(value)
            elif cand.name == self.fallback:
                self.watchdog()

    def _mark_active_spoke(self):
        fallback = self.candidates.get(self.fallback)
        self._fallback_count_at_active = fallback.count if fallback is not None else 0

    def _forward_lockstep(self):
        while True:
            if self.schedule and self.schedule[0][0] <= self.next_step:
                _, name = self.schedule.pop(0)
                previous, reason = self.active, f'schedule (step {self.next_step})'
                if name in self.candidates and self._activate(name, reason):
                    self._notify('switch', previous=previous, active=name, reason=reason)
            cand = self.candidates.get(self.active)
            if cand is None or self.next_step not in cand.buffer:
                return
            value = cand.buffer.pop(self.next_step)
            for other in self.candidates.values():
                while other.buffer and next(iter(other.buffer)) <= self.next_step:
                    other.buffer.popitem(last=False)
            self._forward(value)
            self.next_step += 1

    def _forward(self, value):
        self._send(value)
        wall = self._wall_s()
        if self.last_switch is not None and self.last_switch.get('effective_at_s') is None:
            self.last_switch.update(
                effective_at_s=self._now_s(), effective_step=self.forwarded,
                first_command=value, gap_ms=(wall - self.last_forward_wall) * 1e3)
        self.last_forward_wall = wall
        self.last_forwarded = value
        self.forwarded += 1

    # -- switching ----------------------------------------------------------------------------
    def _activate(self, name, reason):
        """The new active candidate's state (False if it is active already)."""
        previous = self.active
        if name == previous:
            return False
        self.active = name
        self.switches += 1
        self.last_switch = {'from': previous, 'to': name, 'reason': reason,
                            'requested_at_s': self._now_s(), 'effective_at_s': None,
                            'effective_step': None, 'last_command': self.last_forwarded}
        self._mark_active_spoke()
        return True

    def switch_to(self, name, reason):
        """Make `name` the active candidate (effective with its next forwarded command)."""
        previous = self.active
        if not self._activate(name, reason):
            return
        if self.lockstep:
            self._notify('switch', previous=previous, active=name, reason=reason)
            self._forward_lockstep()
            return
        # The new candidate may have answered this step already (the old one not yet): forward
        # that answer now instead of waiting a period for its next one (no gap), and only then
        # tell the others (log, events, the latched active name).
        cand = self.candidates[name]
        if cand.last_wall is not None and cand.last_wall > self.last_forward_wall:
            self._forward(cand.last_value)
        self._notify('switch', previous=previous, active=name, reason=reason)

    def _check_pending(self):
        if self.pending is None:
            return
        name, deadline = self.pending
        cand = self.candidates.get(name)
        if cand is not None and self.is_fresh(cand):
            self.pending = None
            self.switch_to(name, 'request (pending, now fresh)')
        elif self._wall_s() > deadline:
            self.pending = None
            self._notify('pending_timeout', name=name)

    def request(self, args):
        """A switch request {activate, deactivate, strict, timeout} -> the reply dict.

        The caller registers an external candidate (`topic`) with add(builtin=False) first.
        """
        name = args.get('activate') or ''
        deactivate = args.get('deactivate') or ''
        strict = bool(args.get('strict') or False)
        timeout = float(args.get('timeout') or 0.0)
        reply = {'active': self.active, 'previous': self.active,
                 'requested_at_s': self._now_s()}

        def reject(message):
            reply.update(result='rejected', message=message)
            return reply
        if not name and not deactivate:
            return reject('nothing to do: give "activate" (and optionally "deactivate")')
        if name and name not in self.candidates:
            return reject(f'unknown controller "{name}" '
                          f'(known: {", ".join(sorted(self.candidates))})')
        if deactivate and deactivate != self.active:
            if strict:
                return reject(f'"{deactivate}" is not active (active: {self.active})')
            deactivate = ''
        if not name:  # deactivate only: fall back
            name = self.fallback
        if not self.is_fresh(self.candidates[name]):
            if strict or timeout <= 0:
                return reject(f'"{name}" is not fresh (no recent command); nothing changed')
            self.pending = (name, self._wall_s() + timeout)
            reply.update(result='pending', message=f'switch to "{name}" once it is fresh '
                                                   f'(at most {timeout} s)')
            return reply
        self.switch_to(name, 'request')
        reply.update(result='switched', active=self.active,
                     message=f'"{name}" is active from its next command')
        return reply

    # -- watchdog -----------------------------------------------------------------------------
    def _stalled(self, now, timeout):
        """Whether this check came more than `timeout` after the previous one.

        Then the manager itself was stalled, and silence counts anew from this check.
        """
        stalled = self._last_check is not None and now - self._last_check > timeout
        self._last_check = now
        if stalled:
            self._stall_end = now
        return stalled

    def watchdog(self):
        """Check the active candidate's silence (see the module docstring)."""
        self._check_pending()
        cand = self.candidates.get(self.active)
        fallback = self.candidates.get(self.fallback)
        if self.lockstep:
            if cand is not None and self.next_step in cand.buffer:
                return
            now = self._wall_s()
            timeout = self.settings.lockstep_timeout_s
            if self._stalled(now, timeout) or fallback is not None \
                    and self.active != self.fallback and self.next_step not in fallback.buffer:
                return
            silent = now - max(self.last_forward_wall, self._stall_end)
            if silent <= timeout or self.forwarded == 0 and (cand is None or cand.last_s is None):
                return
        else:
            now = self._now_s()
            timeout = self.settings.timeout_s
            if self._stalled(now, timeout) or cand is None or cand.last_s is None:
                return
            silent = now - max(cand.last_s, self._stall_end)
            if silent <= timeout:
                return
            if fallback is not None and self.active != self.fallback and \
                    fallback.count - self._fallback_count_at_active < self.settings.watchdog_steps:
                return
        if self.active == self.fallback or self._tripped == self.active:
            return
        self.watchdog_trips += 1
        if fallback is not None and self.is_fresh(fallback):
            self._notify('watchdog', message=f'{self.active} silent for {silent:.3f} s')
            self.switch_to(self.fallback, f'watchdog: {self.active} silent {silent:.3f} s')
        else:
            self._notify('watchdog', message=f'{self.active} silent for {silent:.3f} s; '
                                             f'fallback not fresh either: pump will go fail-safe')
            self._tripped = self.active   # once per silence: until it speaks again

    # -- reports ------------------------------------------------------------------------------
    def listing(self):
        """The state of every candidate (the list_candidates reply)."""
        now = self._now_s()
        cands = [{'name': c.name, 'topic': c.topic,
                  'state': 'active' if c.name == self.active else 'inactive',
                  'fresh': self.is_fresh(c),
                  'age_s': None if c.last_s is None else now - c.last_s,
                  'last_command': None if math.isnan(c.last_value) else c.last_value,
                  'messages': c.count} for c in self.candidates.values()]
        return {'active': self.active, 'fallback': self.fallback, 'time_s': now,
                'step': self.forwarded, 'switches': self.switches,
                'watchdog_trips': self.watchdog_trips, 'last_switch': self.last_switch,
                'pending': self.pending[0] if self.pending else None, 'candidates': cands}

    def active_fresh(self):
        """Whether the active candidate is fresh (the manager's health)."""
        cand = self.candidates.get(self.active)
        return cand is not None and self.is_fresh(cand)
