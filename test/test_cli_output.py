"""What a user reads: run positions, switch marks and labels of plotted runs, option values."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from thermal_mgmt.analysis import LapSeries, RunSeries, controllers_in_order, switch_marks
from thermal_mgmt.cli import build_parser
from thermal_mgmt.cli.bags import bag_label, plot_bag
from thermal_mgmt.cli.graph import _flow, _param, run_position

SAMPLE = Path(__file__).resolve().parents[1] / 'bags' / 'sample_lap'
INFO = {'dt_s': 0.01, 'steps_per_lap': 11400}


def _series(active=(), switches=(), info=INFO):
    empty = np.array([])
    return RunSeries(info=dict(info), temperature_k=empty, heat_flow_w=empty, flow_kg_s=empty,
                     stamps_s=empty, speed_rpm=empty, full_load=empty,
                     log_s=np.arange(30000) * 0.01, active=list(active),
                     switches=list(switches))


def test_run_position_gives_time_into_the_run_and_the_lap():
    assert run_position(435, INFO) == 'step 435, 4.35 s into the run (lap 1 at 4.35 s)'
    assert run_position(11400 + 250, INFO) == \
        'step 11650, 116.50 s into the run (lap 2 at 2.50 s)'
    assert run_position(435, {}) == 'step 435'          # a graph `run` did not start


def test_flows_carry_the_digits_that_mean_something():
    assert _flow(1.668073218966712) == '1.668' and _flow(0.25) == '0.250' and _flow(None) == '-'


def test_switch_request_parameters_are_typed_by_rclpy():
    from rcl_interfaces.msg import ParameterType
    assert _param('activate', 'ff_pid').value.type == ParameterType.PARAMETER_STRING
    assert _param('strict', True).value.type == ParameterType.PARAMETER_BOOL
    assert _param('timeout', 2.0).value.double_value == 2.0


def test_switch_marks_place_switches_and_watchdog_trips_by_step():
    switches = [{'event': 'switch', 'step': 11500, 'active': 'ff_pid', 'reason': 'request'},
                {'event': 'switch', 'step': 12000, 'active': 'mechanical',
                 'reason': 'watchdog: ff_pid silent 0.031 s'},
                {'event': 'switch', 'step': 100, 'active': 'pid', 'reason': 'request'}]
    series = _series(switches=switches)
    marks = switch_marks(series, slice(11400, 22800), 0.01)
    assert [(round(t, 6), text, kind) for t, text, kind in marks] == [
        (1.0, '-> ff_pid', 'switch'), (6.0, 'watchdog -> mechanical', 'watchdog')]


def test_switch_marks_of_a_bag_without_switch_events_come_from_the_active_topic():
    series = _series(active=[(0.0, 'mechanical'), (150.005, 'ff_pid')])
    (t, text, kind), = switch_marks(series, slice(11400, 22800), 0.01)
    # the first step logged after the change is 15001: 36.01 s into lap 2
    assert t == pytest.approx(36.01) and (text, kind) == ('-> ff_pid', 'switch')


def test_controllers_in_order():
    active = [(0.0, 'mechanical'), (1.0, 'ff_pid'), (1.5, 'ff_pid'), (2.0, 'mechanical')]
    assert controllers_in_order(_series(active=active)) == ['mechanical', 'ff_pid', 'mechanical']
    assert controllers_in_order(_series(info={'controller': 'pid'})) == ['pid']


def test_a_plotted_run_is_labelled_by_its_bag_and_controllers():
    lap = LapSeries(np.array([0.0]), {}, {}, 1, [], ['mechanical', 'ff_pid'])
    assert bag_label('bags/run_A/', lap) == 'run_A: mechanical -> ff_pid'


@pytest.mark.slow
def test_plot_with_a_reference_writes_a_png(tmp_path, capsys):
    out = tmp_path / 'plot.png'
    plot_bag(SAMPLE, out, reference=SAMPLE)
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['plot.png']


def test_negative_ranges_need_no_equals_sign():
    parser = build_parser()
    args = parser.parse_args(['montecarlo', '--samples', '4', '--target', '407', '--out', 'x',
                              '--kp', '-3:-0.5', '--ki', '-.2:-0.01', '--kd=-2:0'])
    assert (args.kp, args.ki, args.kd) == ('-3:-0.5', '-.2:-0.01', '-2:0')
    assert parser.parse_args(['simulate', '--strategy', 'pid', '--kp', '-1.4']).kp == -1.4


def test_building_the_parser_imports_no_heavy_package():
    """cli/__init__.py: `--help` and usage errors load no numba, scipy, matplotlib, ROS or bag
    reader (checked in a fresh interpreter, every subcommand's parser built)."""
    heavy = ('numba', 'scipy', 'matplotlib', 'rclpy', 'foxglove', 'mcap', 'thermal_mgmt.bag')
    code = ('import sys\n'
            'from thermal_mgmt.cli import build_parser\n'
            'build_parser()\n'
            f'print(" ".join(n for n in {heavy!r} if n in sys.modules))')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == []


def test_native_lines_on_stdout_go_to_stderr():
    """A native library writing to descriptor 1 (Fast DDS's std::cout) cannot break --json."""
    script = ('import os, sys\n'
              'from thermal_mgmt import cli\n'
              'def main():\n'
              '    os.write(1, b"native line\\n")\n'
              '    print(\'{"ok": 1}\')\n'
              '    return 0\n'
              'cli.main = main\n'
              'sys.exit(cli.console())\n')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0
    assert done.stdout == '{"ok": 1}\n'
    assert 'native line' in done.stderr
