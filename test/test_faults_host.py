"""A split graph losing a host (real time: a split graph runs at rate 1).

Two launchers as two hosts: P runs the pump actuator (`--only pump_actuator`), E the rest
(`--without pump_actuator`: the pump is P's). Every process of one of them is SIGKILLed at
once, as a host that loses power:
- P lost: E's plant sees no pump answer for `FLOW_LOST_PERIODS` periods and steps with the
  pump's fail-safe flow (its maximum), says so on /diagnostics (in the bag) and on stderr, and
  exits on Ctrl-C with the loss in its one FAILED line;
- E lost: P's pump actuator gets no command for `command_timeout_periods` and goes fail-safe;
  P exits on Ctrl-C and its result shows the fail-safe.
"""
import json
import os
import signal
import time

import numpy as np
import pytest

from conftest import cli_command, descendants, wait_for_line, write_test_lap
from thermal_mgmt import analysis, paths, topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.control.flow_watch import FLOW_LOST_PERIODS, FlowWatch
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config

RUN_S = 30.0


def _launchers(spawned, tmp_path):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=RUN_S)
    common = ['run', '--controller', 'pid', '--lap', lap, '--laps', 1, '--bag', tmp_path / 'bag',
              '--json', '--quiet', '--candidates', 'pid']
    pump_host = spawned.start(cli_command(*common, '--only', 'pump_actuator'))
    plant_host = spawned.start(cli_command(*common, '--without', 'pump_actuator',
                                           '--single-process'))
    wait_for_line(plant_host.stderr, 'graph up', 120)
    return lap, pump_host, plant_host


def _lose_host(proc, survivor, says):
    """After a stretch of the run, SIGKILL the launcher and everything it started at once (the
    host is gone); the survivor says so within 10 s."""
    time.sleep(2.0)   # the graph runs whole for a while before the fault
    victims = [proc.pid] + descendants(proc.pid)
    for pid in victims:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(10)
    wait_for_line(survivor.stderr, says, 10)


def _ask_to_stop(proc):
    """Ctrl-C the surviving launcher: exit 130, one FAILED line naming the pump's fault."""
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == 130, err[-2000:]
    assert 'Traceback' not in err and 'interrupted' in err
    failed = [line for line in err.splitlines() if line.startswith('FAILED:')]
    assert len(failed) == 1 and 'pump_actuator' in failed[0] and 'fail-safe' in failed[0]
    return json.loads(out)


def _plant_diagnostics(bag):
    """(header stamp ns, values) of every engine_plant status in the bag."""
    out = []
    with open_bag(bag) as b:
        for _, msg in b.decoded([topics.DIAGNOSTICS], log_time_order=False):
            for status in msg.status:
                if status.hardware_id == 'engine_plant':
                    out.append({kv.key: kv.value for kv in status.values})
    return out


@pytest.mark.slow
@pytest.mark.ros
def test_pump_host_lost(realtime_alone, spawned, tmp_path):
    lap, pump_host, plant_host = _launchers(spawned, tmp_path)
    _lose_host(pump_host, plant_host, 'the pump is lost')
    time.sleep(2.0)   # a stretch of the run on the fail-safe before asking it to stop
    result = _ask_to_stop(plant_host)
    assert result['interrupted']

    bag = tmp_path / 'bag'
    statuses = _plant_diagnostics(bag)
    lost = [s for s in statuses if s.get('pump_lost') == 'True']
    assert lost, 'the loss is not in the bag'
    detected_at = int(lost[0]['step'])
    series = analysis.read_run(bag)
    cfg = load_config(paths.default_config_path())
    dt = cfg.control.period_s
    # the last step the pump answered (its answer carries the stamp of the T_k it answers)
    last_answered = int(np.searchsorted(series.stamps_ns, series.answer_stamps_ns.max()))
    assert 0 < detected_at - last_answered <= FLOW_LOST_PERIODS + 1, (detected_at,
                                                                     last_answered)
    # the fail-safe: from the detection on, each recorded step is the model's step at the
    # pump's maximum flow; the operating point is the lap's of that step or a neighbour (in
    # real time the plant takes the lap player's latest values, a tick early or late)
    speeds, loads = load_lap(lap).steps(dt)
    combustion = CombustionModel(cfg.combustion)
    e = cfg.engine
    # every T_k the plant published (read_run stops where the pump's flows stop)
    with open_bag(bag) as b:
        temps = np.array([topics.celsius_to_kelvin(msg.temperature) for _, msg in
                          b.decoded([topics.HEAD_TEMPERATURE], log_time_order=False)])
    assert temps.size >= detected_at + 100   # one T per step, none lost

    def step_error(k, flow):
        return min(abs(temps[k + 1] - physics.plant_step(
            temps[k], flow, *combustion.point(speeds[j], loads[j]), dt, *e.plant_args())[0])
            for j in (k - 1, k, k + 1))

    checked = 0
    for k in range(detected_at + 1, detected_at + 100):
        assert step_error(k, cfg.pump.max_flow_kg_s) < 1e-6, k
        checked += 1
    # and the check tells the flows apart: the last flow the pump reported does not fit
    assert step_error(detected_at + 1, float(series.flow_kg_s[-1])) > 1e-4
    assert checked == 99


@pytest.mark.slow
@pytest.mark.ros
def test_plant_host_lost(realtime_alone, spawned, tmp_path):
    _, pump_host, plant_host = _launchers(spawned, tmp_path)
    _lose_host(plant_host, pump_host, 'the pump went fail-safe')
    pump = _ask_to_stop(pump_host)['stats']['pump_actuator']['values']
    assert pump['fail_safe'] == 'True' and pump['fail_safe_entries'] == '1', pump


def test_flow_watch_rule():
    watch = FlowWatch(lost_periods=3, fail_safe_flow=4.5)
    assert [watch.tick(a) for a in (True, False, False)] == [None, None, None]
    assert watch.flow(1.2) == 1.2 and not watch.lost
    assert watch.tick(False) == 'lost' and watch.lost and watch.flow(1.2) == 4.5
    assert watch.tick(False) is None and watch.lost_count == 1   # once per silence
    assert watch.tick(True) == 'back' and watch.flow(1.2) == 1.2
    assert [watch.tick(False) for _ in range(3)][-1] == 'lost' and watch.lost_count == 2
