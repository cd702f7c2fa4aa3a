"""A stalled controller in lock-step: blocked 50 ms once, later 5 s (SIGSTOP, SIGCONT).

The ring waits for the active controller each step; a stall shorter than the manager's
`lockstep_timeout_s` (0.5 s of wall time) only delays it, a longer one makes the manager fall
back to the mechanical pump and record that in the bag. The run never deadlocks: every step of
it is answered and recorded.

Not met on every run: the plant's publish of T_k (reliable, depth 1000) was seen blocked in the
middleware behind the stopped reader for longer than the node's hang guard (10 s), on a machine
running lock-step at under 1x real time; the plant then exits and the run stops at that step.
The block is not the shared-memory transport's: with a UDPv4-only profile the stopped and
resumed controller itself blocked in its diagnostics publish past the guard, and the plant was
also seen blocked in a take of its flow input. Until no rmw call can block behind a stalled peer,
the test is an expected failure that may pass.
"""
import json
import os
import signal
import time

import pytest

from conftest import cli_command, descendants, wait_for_line, write_test_lap
from thermal_mgmt import analysis
from thermal_mgmt.control.manager import Settings

SHORT_S, LONG_S = 0.05, 5.0


def _child_pid(proc, node_name):
    """The pid of the node's own process (`-r MODULE:__node:=NAME`)."""
    for pid in descendants(proc.pid):
        try:
            cmdline = open(f'/proc/{pid}/cmdline', 'rb').read().split(b'\0')
        except OSError:
            continue
        if any(arg.endswith(f'__node:={node_name}'.encode()) for arg in cmdline):
            return pid
    raise AssertionError(f'no process for {node_name}')


def _block(pid, seconds):
    """The process does not run for `seconds` (the controller blocks)."""
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)   # the fault itself: how long the controller is blocked
    finally:
        os.kill(pid, signal.SIGCONT)


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.xfail(strict=False, reason='the plant can block in publish behind a stopped reader '
                                        'past its 10 s hang guard (see the module docstring)')
def test_stalled_controller_in_lockstep(spawned, tmp_path):
    assert Settings().lockstep_timeout_s == 0.5   # between the two stalls
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=20.0)
    bag = tmp_path / 'stall'
    proc = spawned.start(cli_command('run', '--json', '--controller', 'pid', '--lockstep',
                                     '--laps', 3, '--lap', lap, '--bag', bag,
                                     '--processes', 'per-node'))
    wait_for_line(proc.stderr, 'graph up', 90)
    pid = _child_pid(proc, 'pid_controller')
    _block(pid, SHORT_S)
    time.sleep(1.0)       # the ring runs on between the two faults
    stalled_at = time.monotonic()
    _block(pid, LONG_S)
    out, err = proc.communicate(timeout=300)
    result = json.loads(out)
    assert 'Traceback' not in err.decode()
    assert result['crashed'] == [], result['crashed']
    assert proc.returncode == 0
    series = analysis.read_run(bag)
    # no deadlock: every step of the run was answered and recorded
    assert series.temperature_k.size == result['run']['steps']
    # one fallback, for the long stall, said in the bag with its reason
    watchdog = [s for s in series.switches if 'watchdog' in str(s.get('reason', ''))]
    assert len(watchdog) == 1, series.switches
    assert watchdog[0]['previous'] == 'pid' and watchdog[0]['active'] == 'mechanical'
    assert result['stats']['controller_manager']['values']['watchdog_trips'] == '1'
    assert [name for _, name in series.active][-1] == 'mechanical'
    assert time.monotonic() - stalled_at >= LONG_S
