"""Faults: invalid commands, pump fail-safe, a killed controller (fallback keeps the head below
the mechanical pump's maximum), Ctrl-C and SIGKILL of `run`."""
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import alive, cli_command, descendants, wait_for_line, write_test_lap
from thermal_mgmt import analysis, paths, topics
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config

PID_COMMAND = topics.candidate_command_topic('pid')
pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture
def ros():
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    owned = not rclpy.ok()  # other modules' fixtures may keep the default context up
    if owned:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('test_graph_faults')
    yield rclpy, node
    node.destroy_node()
    if owned:
        rclpy.shutdown()


def spin_for(rclpy, node, seconds, until=lambda: False):
    from rclpy.experimental import EventsExecutor
    ex = EventsExecutor()
    ex.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not until():
        ex.spin_once(timeout_sec=0.01)
    ex.remove_node(node)


def test_pump_rejects_invalid_commands_and_fails_safe(ros, spawned):
    rclpy, node = ros
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64

    from thermal_mgmt import topics
    from thermal_mgmt.nodes import common
    pump = spawned.start([sys.executable, '-m', 'thermal_mgmt.nodes.pump_actuator', '--ros-args',
                          '-p', 'diagnostics_period_s:=0.2'])
    flows, diags = [], []
    node.create_subscription(Float64, topics.PUMP_FLOW, lambda m: flows.append(m.data),
                             common.DATA_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: diags.extend(
        {kv.key: kv.value for kv in s.values}
        for s in m.status if s.hardware_id == 'pump_actuator'),
        common.DIAG_QOS)
    pub = node.create_publisher(Float64, topics.PUMP_COMMAND, common.DATA_QOS)
    spin_for(rclpy, node, 15, until=lambda: pub.get_subscription_count() > 0 and diags)
    assert pub.get_subscription_count() == 1, 'pump not discovered'
    bad = [math.nan, math.inf, -math.inf, -1.0, 1e9]
    for value in [1.0] + bad + [2.0]:
        pub.publish(Float64(data=value))
        spin_for(rclpy, node, 0.005)
    spin_for(rclpy, node, 0.3, until=lambda: len(flows) >= 7)
    assert len(flows) >= 7
    assert all(math.isfinite(f) and 0.25 <= f <= 4.5 for f in flows)
    diags.clear()
    spin_for(rclpy, node, 1.0, until=lambda: diags and diags[-1]['fail_safe'] == 'True')
    last = diags[-1]
    assert int(last['rejected']) == 3 and int(last['clamped']) == 2
    # no commands any more: fail-safe ramps the flow to the maximum
    assert last['fail_safe'] == 'True' and int(last['fail_safe_entries']) >= 1
    spin_for(rclpy, node, 2.0)
    assert flows[-1] > 4.4
    assert pump.poll() is None


def _launch(spawned, *args):
    proc = spawned.start(cli_command('run', '--json', *args))
    lines = wait_for_line(proc.stderr, 'graph up', 60)
    return proc, lines


def _child_pid(proc, node_name):
    for pid in descendants(proc.pid):
        try:
            cmdline = open(f'/proc/{pid}/cmdline', 'rb').read().split(b'\0')
        except OSError:
            continue
        # the node's own process (`-r MODULE:__node:=NAME`) or a container (`MODULE:CLASS:NAME`)
        if any(arg.endswith((f'__node:={node_name}'.encode(), f':{node_name}'.encode()))
               for arg in cmdline):
            return pid
    raise AssertionError(f'no process for {node_name}')


@pytest.fixture
def pid_commands():
    """Counts /controller/pid/flow_command in this process (subscribed before the graph starts)."""
    from std_msgs.msg import Float64

    from conftest import TopicCounter
    counter = TopicCounter('test_graph_faults_counter')
    counter.watch(PID_COMMAND, Float64)
    yield counter
    counter.close()


def test_killed_controller_falls_back_within_timeout(realtime_alone_test, spawned, tmp_path,
                                                    pid_commands):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=8.0)
    bag = tmp_path / 'kill'
    proc, _ = _launch(spawned, '--controller', 'pid', '--laps', 1, '--lap', lap, '--bag', bag,
                      '--candidates', 'pid')
    pid_commands.wait(PID_COMMAND, 200, timeout_s=5)     # the PID has driven the pump for 2 s
    victim = _child_pid(proc, 'pid_controller')
    import os
    os.kill(victim, signal.SIGKILL)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err          # a node crashed: reported, non-zero at the end
    result = json.loads(out)
    assert [c['node'] for c in result['crashed']] == ['pid_controller']
    assert result['metrics'], 'the run went on and produced metrics'
    series = analysis.read_run(bag)
    from thermal_mgmt.bag import open_bag
    with open_bag(bag) as b:
        pid_times = [m.log_time_ns * 1e-9 for m in b.messages(['/controller/pid/flow_command'])]
    switches = [(t, name) for t, name in series.active if name == 'mechanical']
    assert switches, 'the manager never fell back to mechanical'
    takeover = switches[0][0] - pid_times[-1]
    # watchdog: 3 periods (30 ms) + one check period + scheduling slack
    assert 0 < takeover < 0.1, takeover
    # and the pump got commands without a long gap (no fail-safe: max flow never commanded)
    cmd_times = [t for t, _ in series.command]
    gaps = [b - a for a, b in zip(cmd_times, cmd_times[1:]) if a >= pid_times[-1] - 0.1]
    assert max(gaps[:20]) < 0.1
    # the engine is protected: after the fallback the head follows the mechanical pump taken
    # over from the state at the fallback (the model's own steps, from the recorded T and flow)
    cfg = load_config(paths.default_config_path())
    dt, e, p = cfg.control.period_s, cfg.engine, cfg.pump
    first = int(np.searchsorted(series.log_s, switches[0][0]))
    temperature, flow = series.temperature_k[first], series.flow_kg_s[first - 1]
    speeds, loads = load_lap(lap).steps(dt)
    combustion = CombustionModel(cfg.combustion)
    limit_k = temperature
    for speed, full in zip(speeds[first:], loads[first:]):
        command = physics.mechanical_flow(speed, result['run']['ratio_kg_s_rpm'])
        flow = physics.pump_step(flow, command, dt, p.time_constant_s, p.min_flow_kg_s,
                                 p.max_flow_kg_s)
        temperature = physics.plant_step(temperature, flow, *combustion.point(speed, full), dt,
                                         *e.plant_args())[0]
        limit_k = max(limit_k, temperature)
    after = series.temperature_k[first:]
    # 0.05 K: the 30-100 ms of the takeover, when the pump still held the dead PID command
    assert after.size > 100 and after.max() < limit_k + 0.05, (after.max(), limit_k)


def test_killed_controller_falls_back_in_lockstep(spawned, tmp_path, pid_commands):
    """Lock-step waits for the active controller; its death must not hang the ring."""
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=60.0)
    bag = tmp_path / 'kill_lockstep'
    proc, _ = _launch(spawned, '--controller', 'pid', '--lockstep', '--laps', 1, '--lap', lap,
                      '--bag', bag, '--processes', 'per-node')
    pid_commands.wait(PID_COMMAND, 100, timeout_s=30)    # mid-lap: the ring is stepping
    import os
    os.kill(_child_pid(proc, 'pid_controller'), signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    result = json.loads(out)
    crashed = [c['node'] for c in result['crashed']]
    assert crashed == ['pid_controller'], json.dumps(result['crashed'])
    series = analysis.read_run(bag)
    assert series.temperature_k.size == result['run']['steps']   # every step was answered
    assert [name for _, name in series.active][-1] == 'mechanical'
    assert result['stats']['controller_manager']['values']['watchdog_trips'] == '1'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGKILL])
def test_stopping_run_leaves_no_process(spawned, tmp_path, sig):
    from std_msgs.msg import Float64

    from conftest import TopicCounter
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=30.0)
    counter = TopicCounter('test_stop_counter')
    counter.watch(topics.PUMP_COMMAND, Float64)
    try:
        proc, _ = _launch(spawned, '--controller', 'mechanical', '--laps', 1, '--lap', lap,
                          '--bag', tmp_path / 'bag', '--candidates', 'mechanical')
        children = spawned.remember_tree(proc)
        assert len(children) >= 6
        counter.wait(topics.PUMP_COMMAND, 50, timeout_s=15)   # stopped mid-run
    finally:
        counter.close()
    proc.send_signal(sig)
    proc.wait(30)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(alive(p) for p in children):
        time.sleep(0.1)
    assert not [p for p in children if alive(p)], 'node processes survived the launcher'
    if sig == signal.SIGINT:
        assert proc.returncode == 130


_STUCK_NODE = """
import time, rclpy
from thermal_mgmt.nodes import common
rclpy.init()
node = rclpy.create_node('stuck_node')
node.create_timer(0.1, lambda: time.sleep(600))   # the main loop never comes back
common.spin(node)
"""


def test_stuck_node_process_exits(spawned):
    """A node whose main loop hangs (e.g. blocked in the middleware) ends itself: no orphan."""
    from thermal_mgmt.nodes.common import HANG_EXIT_S
    proc = spawned.start([sys.executable, '-c', _STUCK_NODE])
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=HANG_EXIT_S + 20)
    assert proc.returncode != 0
    assert HANG_EXIT_S - 1 <= time.monotonic() - t0 <= HANG_EXIT_S + 15
    assert b'Timeout' in err and b'<lambda>' in err, err[-2000:]   # where it hung, in the log


@pytest.mark.parametrize('args, needle', [
    (['--controller', 'nonsense'], 'unknown controller'),
    (['--lap', '/nonexistent/lap.csv'], 'cannot read lap file'),
    (['--config', '/nonexistent/model.yaml'], 'cannot read config'),
    (['--lockstep', '--rate', '5'], 'not allowed with'),
    (['--lockstep', '--graph-config', 'SHORT_LOOKAHEAD'], 'lookahead_steps 10: must be'),
    (['--lockstep', '--processes', '/nonexistent/layout.yaml'], 'no such layout file'),
    (['--switch', '5:pid'], '--switch needs --lockstep'),
])
def test_bad_input_is_one_line_exit_2(args, needle, tmp_path):
    if 'SHORT_LOOKAHEAD' in args:   # a lap player that would wait for /clock forever
        graph = tmp_path / 'graph.yaml'
        graph.write_text('lap_player:\n  ros__parameters:\n    lookahead_steps: 10\n')
        args = [str(graph) if a == 'SHORT_LOOKAHEAD' else a for a in args]
    proc = subprocess.run(cli_command('run', *args), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert 'Traceback' not in proc.stderr
