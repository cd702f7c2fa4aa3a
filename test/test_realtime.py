"""The real-time process setup (thermal_mgmt.realtime): what the kernel really gives, read back.

Runs as root here, so SCHED_FIFO and mlockall really take effect; every test restores
SCHED_OTHER and unlocked memory. The probes run in a child process where they change the
scheduling of the whole process (the pytest process itself must not stay real-time).
"""
import os
import subprocess
import sys
import threading

import pytest

from thermal_mgmt import realtime
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph import ladder

pytestmark = pytest.mark.skipif(realtime.fifo_permission(10) != '',
                                reason='SCHED_FIFO not permitted here')


@pytest.fixture
def restored():
    """Leave the test process as it was: SCHED_OTHER, memory unlocked, every CPU."""
    cpus = os.sched_getaffinity(0)
    yield
    realtime.restore()
    os.sched_setaffinity(0, cpus)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_fifo_every_thread_memory_locked(restored):
    """Threads that exist before apply and threads made after it all run SCHED_FIFO 37."""
    stop = threading.Event()
    before = threading.Thread(target=stop.wait, name='before')
    before.start()
    try:
        setup = realtime.apply(realtime.Request(policy='on', priority=37))
        seen = {}
        after = threading.Thread(target=lambda: seen.update(
            s=os.sched_getscheduler(0), p=os.sched_getparam(0).sched_priority))
        after.start()
        after.join()
        report = setup.report()
        assert (report['policy'], report['priority']) == ('SCHED_FIFO', 37)
        assert report['threads'] == report['threads_fifo'] >= 2
        assert os.sched_getscheduler(before.native_id) == os.SCHED_FIFO
        assert seen == {'s': os.SCHED_FIFO, 'p': 37}      # inherited by a new thread
        assert report['memory_locked'] and report['locked_kib'] > 1000
        assert not setup.warning
    finally:
        stop.set()
        before.join()


def test_off_changes_nothing(restored):
    """policy off: SCHED_OTHER stays, nothing locked."""
    setup = realtime.apply(realtime.Request(policy='off', priority=50))
    report = setup.report()
    assert (report['policy'], report['priority'], report['threads_fifo']) == ('SCHED_OTHER', 0, 0)
    assert not report['memory_locked']


def test_affinity_read_back(restored):
    """The CPU list is applied to the process and read back from the kernel."""
    setup = realtime.apply(realtime.Request(policy='off', cpus=(0,)))
    assert setup.report()['cpu_affinity'] == '0'
    assert os.sched_getaffinity(0) == {0}


_UNPRIVILEGED = r'''
import os, resource, sys
from thermal_mgmt import realtime
from thermal_mgmt.errors import UserError
os.setgroups([]); os.setgid(65534); os.setuid(65534)     # nobody: rtprio limit 0, no capability
setup = realtime.apply(realtime.Request(policy='auto', priority=50))
print(setup.report()['policy'])
print(setup.warning)
try:
    realtime.apply(realtime.Request(policy='on', priority=50))
except UserError as exc:
    print('on:', exc)
'''


def test_not_permitted_auto_warns_on_fails():
    """As an unprivileged user: auto keeps SCHED_OTHER with one line that says how to grant it;
    on fails with that line."""
    out = subprocess.run([sys.executable, '-c', _UNPRIVILEGED], capture_output=True, text=True,
                         timeout=30, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.returncode == 0, out.stderr
    policy, warning, failure = out.stdout.strip().splitlines()
    assert policy == 'SCHED_OTHER'
    for line in (warning, failure):
        assert 'not permitted' in line and 'rtprio' in line and 'limits.conf' in line
        assert 'CAP_SYS_NICE' in line


def test_ladder_and_checks():
    """The ladder: plant highest, then pump, manager, controllers; lap player below; clipped."""
    p = {n: ladder.ladder_priority(n, 50) for n in ladder.LADDER}
    assert p['engine_plant'] > p['pump_actuator'] > p['controller_manager'] > p['pid_controller']
    assert p['pid_controller'] > p['lap_player']
    assert ladder.ladder_priority('engine_plant', 95) == 99
    assert ladder.ladder_priority('lap_player', 1) == 1
    assert realtime.parse_cpus('0-1') == (0, 1)
    assert realtime.format_cpus([0, 1, 3]) == '0-1,3'
    for bad in ('x', '1-0', '-1', '999'):
        with pytest.raises(UserError):
            realtime.parse_cpus(bad)
    for bad in (-1, 100, 1.5, True):
        with pytest.raises(UserError):
            realtime.check_priority(bad)
    with pytest.raises(UserError):
        realtime.check_policy('yes')


def test_period_counter_hand_counted():
    """Slots 0, 10, 20, 50 ms (two skipped), the 20 ms step 3 ms late: counted by hand."""
    from thermal_mgmt.periods import PeriodCounter
    ms = 1_000_000
    c = PeriodCounter(10 * ms)
    for slot, ran in ((0, 0.2), (10, 10.5), (20, 23.0), (50, 50.1)):
        c.observe(slot * ms, int(ran * ms))
    assert c.values() == {'steps_counted': 4, 'missed_periods': 2, 'late_periods': 1,
                          'worst_late_ms': 3.0}
    t = PeriodCounter(10 * ms)      # event driven: due one period after the previous step
    for ran in (0, 10, 21.5, 31.5, 61.5):
        t.tick(int(ran * ms))
    assert t.values() == {'steps_counted': 5, 'missed_periods': 2, 'late_periods': 2,
                          'worst_late_ms': 20.0}


def test_pure_modules_load_no_ros():
    """realtime and periods import no rclpy (a fresh interpreter's modules after the import)."""
    code = ('import sys, thermal_mgmt.realtime, thermal_mgmt.periods; '
            'print(sorted(m for m in sys.modules if m.startswith("rcl")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=30, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.returncode == 0 and out.stdout.strip() == '[]', out.stdout + out.stderr


_PLACED_NODE = """
import os, signal, sys, threading
import rclpy.node
from thermal_mgmt.nodes import runtime

class Probe(rclpy.node.Node):
    def close(self):   # the policy of every thread while the process closes
        tids = os.listdir('/proc/self/task')
        with open(sys.argv[1], 'w') as out:
            out.write(' '.join(str(os.sched_getscheduler(int(t))) for t in tids))

def make():
    node = Probe('placed_probe')
    # placed at FIFO from outside, as the launcher places the recorder
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
    threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGTERM)).start()
    return [node]

sys.exit(runtime.run(make))
"""


def test_a_process_placed_at_fifo_closes_at_normal_priority(tmp_path):
    """Not only nodes that set up real time themselves: the close runs at SCHED_OTHER."""
    out = tmp_path / 'policies'
    proc = subprocess.run([sys.executable, '-c', _PLACED_NODE, str(out)], timeout=60,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    policies = {int(p) for p in out.read_text().split()}
    assert policies == {os.SCHED_OTHER}, policies
