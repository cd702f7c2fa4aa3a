"""The controller manager's rules without ROS: forwarding, switches, freshness, watchdog."""
import pytest

from thermal_mgmt.control.manager import Settings, SwitchRules
from thermal_mgmt.control.schedule import parse_schedule

DT = 0.01


class Clock:
    """A node clock and a wall clock the test moves by hand."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def rules(lockstep=False, **kw):
    clock = Clock()
    sent, events = [], []
    r = SwitchRules(Settings(lockstep=lockstep, timeout_s=3 * DT, watchdog_steps=3, **kw),
                    now_s=clock, wall_s=clock, forward=sent.append,
                    notify=lambda kind, **f: events.append((kind, f)))
    for name in ('mechanical', 'pid', 'ff_pid'):
        r.add(name, f'/controller/{name}/flow_command')
    return r, clock, sent, events


def step(r, clock, answers, dt=DT):
    """One real-time period: every candidate in `answers` speaks once."""
    clock.t += dt
    for name, value in answers.items():
        clock.t += 1e-5          # messages of one period arrive one after the other
        r.on_command(name, value)


def test_realtime_forwards_only_the_active():
    r, clock, sent, _ = rules()
    step(r, clock, {'mechanical': 1.0, 'pid': 2.0})
    step(r, clock, {'pid': 2.1, 'mechanical': 1.1})
    assert sent == [1.0, 1.1] and r.forwarded == 2


def test_strict_switch_rules():
    r, clock, sent, _ = rules()
    step(r, clock, {'mechanical': 1.0, 'pid': 2.0})
    assert r.request({'activate': 'nope', 'strict': True})['result'] == 'rejected'
    reply = r.request({'activate': 'pid', 'deactivate': 'ff_pid', 'strict': True})
    assert reply['result'] == 'rejected' and 'is not active' in reply['message']
    reply = r.request({'activate': 'ff_pid', 'strict': True})     # never spoke: not fresh
    assert reply['result'] == 'rejected' and 'not fresh' in reply['message']
    assert r.active == 'mechanical' and r.switches == 0
    reply = r.request({'activate': 'pid', 'deactivate': 'mechanical', 'strict': True})
    assert reply['result'] == 'switched' and r.active == 'pid'
    # pid had answered this period after the last forward: its answer goes out at once (no gap)
    assert sent[-1] == 2.0
    assert r.last_switch['effective_step'] == 1 and r.last_switch['first_command'] == 2.0


def test_best_effort_ignores_unknown_deactivate_and_pending_switch():
    r, clock, sent, events = rules()
    step(r, clock, {'mechanical': 1.0})
    reply = r.request({'activate': 'ff_pid', 'deactivate': 'pid', 'timeout': 0.05})
    assert reply['result'] == 'pending' and r.active == 'mechanical'
    step(r, clock, {'mechanical': 1.1})
    assert r.pending is not None
    step(r, clock, {'ff_pid': 3.0, 'mechanical': 1.2})   # ff_pid speaks: fresh, switch taken
    assert r.active == 'ff_pid' and r.pending is None
    assert sent[-1] == 3.0 and sent.count(3.0) == 1      # its command once, at once
    assert [k for k, _ in events] == ['switch']
    # a pending switch whose candidate stays silent is dropped after its timeout
    reply = r.request({'activate': 'pid', 'timeout': 0.02})
    assert reply['result'] == 'pending'
    for _ in range(4):
        step(r, clock, {'ff_pid': 3.0, 'mechanical': 1.2})
    assert r.pending is None and r.active == 'ff_pid'
    assert events[-1] == ('pending_timeout', {'name': 'pid'})


def test_freshness_realtime():
    r, clock, _, _ = rules()
    step(r, clock, {'pid': 2.0})
    cand = r.candidates['pid']
    clock.t += 2.9 * DT
    assert r.is_fresh(cand)
    clock.t += 0.2 * DT
    assert not r.is_fresh(cand) and not r.is_fresh(r.candidates['ff_pid'])


def test_realtime_watchdog_falls_back_after_timeout():
    r, clock, sent, events = rules(active='pid')
    for k in range(5):
        step(r, clock, {'pid': 2.0, 'mechanical': 1.0})
    for k in range(2):       # pid silent; the fallback goes on
        step(r, clock, {'mechanical': 1.0})
    assert r.active == 'pid'                     # 20 ms: not more than the timeout (30 ms)
    step(r, clock, {'mechanical': 1.0})
    step(r, clock, {'mechanical': 1.05})
    assert r.active == 'mechanical' and r.watchdog_trips == 1
    assert events[0][0] == 'watchdog' and events[1][1]['reason'].startswith('watchdog')
    step(r, clock, {'mechanical': 1.1})
    assert sent[-1] == 1.1


def test_no_false_trip_on_a_ring_stall():
    """Every candidate silent alike (the plant stalled), or the manager itself stalled."""
    r, clock, _, _ = rules(active='pid')
    for _ in range(5):
        step(r, clock, {'pid': 2.0, 'mechanical': 1.0})
    clock.t += 0.5                               # the whole ring stalls 500 ms
    step(r, clock, {'mechanical': 1.0, 'pid': 2.0})
    r.watchdog()
    assert r.active == 'pid' and r.watchdog_trips == 0
    # the manager was stalled 200 ms: both candidates' queued answers arrive at once
    clock.t += 0.2
    for _ in range(20):
        r.on_command('mechanical', 1.0)
        r.on_command('pid', 2.0)
    assert r.active == 'pid' and r.watchdog_trips == 0


def test_silent_fallback_leaves_it_to_the_pump():
    """Active and fallback silent alike: no switch to a dead fallback (the pump fails safe)."""
    r, clock, sent, events = rules(active='pid', fallback='ff_pid')
    step(r, clock, {'pid': 2.0})
    for _ in range(10):
        clock.t += DT
        r.on_command('mechanical', 1.0)      # not the fallback: no verdict
        r.watchdog()
    assert r.watchdog_trips == 0 and r.active == 'pid' and sent == [2.0]


def lockstep_answer(r, name, values):
    for v in values:
        r.on_command(name, v)


def test_lockstep_forwards_each_step_once_in_order():
    r, clock, sent, _ = rules(lockstep=True, active='pid')
    lockstep_answer(r, 'mechanical', [1.0, 1.1, 1.2])   # fallback ahead of the active one
    assert sent == []
    lockstep_answer(r, 'pid', [2.0, 2.1])
    assert sent == [2.0, 2.1] and r.next_step == 2
    r.request({'activate': 'mechanical'})
    assert sent == [2.0, 2.1, 1.2] and r.next_step == 3      # step 2 from the new active
    lockstep_answer(r, 'pid', [2.2, 2.3])
    lockstep_answer(r, 'mechanical', [1.3])
    assert sent == [2.0, 2.1, 1.2, 1.3]


def test_lockstep_schedule_switches_exactly_at_its_step():
    r, clock, sent, events = rules(lockstep=True, active='mechanical',
                                   schedule=((2, 'pid'), (4, 'ff_pid')))
    for k in range(6):
        # answers arrive in any order between candidates; the step decides
        for name in ('pid', 'ff_pid', 'mechanical') if k % 2 else ('mechanical', 'ff_pid', 'pid'):
            r.on_command(name, {'mechanical': 1.0, 'pid': 2.0, 'ff_pid': 3.0}[name] + k / 10)
    assert sent == pytest.approx([1.0, 1.1, 2.2, 2.3, 3.4, 3.5])
    assert [f['reason'] for k, f in events] == ['schedule (step 2)', 'schedule (step 4)']
    assert r.switches == 2 and r.last_switch['effective_step'] == 4


def test_lockstep_freshness_and_watchdog_on_wall_time():
    r, clock, sent, events = rules(lockstep=True, active='pid', lockstep_timeout_s=0.5)
    lockstep_answer(r, 'pid', [2.0])
    lockstep_answer(r, 'mechanical', [1.0, 1.1])
    assert r.is_fresh(r.candidates['pid'])          # it spoke within the wall timeout
    r.watchdog()
    clock.t += 0.3
    r.watchdog()
    assert r.active == 'pid'                        # 0.3 s: within the timeout
    clock.t += 0.3
    r.watchdog()
    assert r.active == 'mechanical' and r.watchdog_trips == 1
    assert sent == [2.0, 1.1]                       # step 1 from the fallback, no step lost


def test_lockstep_no_trip_while_the_fallback_waits_too():
    """A stall upstream of every candidate (plant, lap player) is no controller failure."""
    r, clock, _, _ = rules(lockstep=True, active='pid')
    lockstep_answer(r, 'pid', [2.0])
    lockstep_answer(r, 'mechanical', [1.0])
    for _ in range(10):
        clock.t += 0.3
        r.watchdog()
    assert r.active == 'pid' and r.watchdog_trips == 0


def test_parse_schedule():
    assert parse_schedule('') == ()
    assert parse_schedule('12:pid, 40:ff_pid') == ((12, 'pid'), (40, 'ff_pid'))
    with pytest.raises(ValueError):
        parse_schedule('x:pid')
    with pytest.raises(ValueError):
        parse_schedule('40:pid,12:ff_pid')


def test_lockstep_no_trip_right_after_a_process_stall():
    """The process stalled 0.6 s: the first check defers, and silence counts anew from it, so
    the next check (before the queued answers are taken) does not trip."""
    r, clock, sent, _ = rules(lockstep=True, active='pid', lockstep_timeout_s=0.5)
    lockstep_answer(r, 'mechanical', [1.0, 1.1, 1.2])
    lockstep_answer(r, 'pid', [2.0])
    r.watchdog()
    clock.t += 0.6                       # nothing ran, timers included
    r.watchdog()                         # stalled: defers
    for _ in range(10):
        clock.t += 0.01
        r.watchdog()
    assert r.active == 'pid' and r.watchdog_trips == 0
    lockstep_answer(r, 'pid', [2.1])
    assert sent == [2.0, 2.1]
    clock.t += 0.6                       # now pid is really silent (the process runs)
    for _ in range(60):
        clock.t += 0.01
        r.watchdog()
    assert r.active == 'mechanical' and r.watchdog_trips == 1 and sent == [2.0, 2.1, 1.2]
