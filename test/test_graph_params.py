"""Typed node parameters: ranges from the model's bounds, integers widened, bad files exit 2."""
import signal
import subprocess
import sys

import pytest

from thermal_mgmt.model import validation


def _node(params_file, *args):
    """Run the plant node on `params_file`; (returncode, stderr) if it ends within 30 s."""
    proc = subprocess.Popen([sys.executable, '-m', 'thermal_mgmt.nodes.engine_plant', *args,
                             '--ros-args', '--params-file', str(params_file)],
                            stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
        return None, err
    return proc.returncode, err


@pytest.mark.parametrize('section, text, needle', [
    ('engine_plant', 'rate: -1.0', 'parameter rate = -1.0: must be a number > 0'),
    ('engine_plant', 'rate: 0.0', 'parameter rate = 0.0: must be a number > 0'),
    ('engine_plant', 'steps: 2.0', 'parameter steps = 2.0: must be an integer >= 0'),
    ('engine_plant', 'plant: 3', 'parameter plant = 3: must be a string'),
    ('/**', 'control: {pid: {kp_kg_k_s: 1.0}}',
     'parameter control.pid.kp_kg_k_s = 1.0: must be a number <= 0'),
    ('/**', 'engine: {coolant_pressure_pa: 1.0}',
     'parameter engine.coolant_pressure_pa = 1.0: must be a number within 1000..2e+07'),
])
@pytest.mark.slow
def test_bad_params_file_is_one_line_exit_2(tmp_path, section, text, needle):
    path = tmp_path / 'bad.yaml'
    path.write_text(f'{section}:\n  ros__parameters:\n    {text}\n')
    code, err = _node(path)
    assert code == 2, err
    assert needle in err and len(err.strip().splitlines()) == 1, err


def test_model_ranges_come_from_validation():
    from thermal_mgmt.nodes.parameters import model_parameter
    value, descriptor = model_parameter('control.pid.kd_kg_k', -1)
    assert value == -1.0 and isinstance(value, float)
    rng = descriptor.floating_point_range[0]
    assert (rng.from_value, rng.to_value) == validation.NONPOSITIVE
    _, fixed = model_parameter('engine.coolant_pressure_pa', 350000.0)
    rng = fixed.floating_point_range[0]
    assert fixed.read_only and (rng.from_value, rng.to_value) == \
        validation.COOLANT_PRESSURE_RANGE_PA
    value, laps = model_parameter('simulation.laps', 3)
    assert value == 3 and laps.integer_range[0].from_value == validation.LAPS_RANGE[0]
    # "> 0" is exact: the smallest positive double is the closed range's low end
    _, positive = model_parameter('pump.time_constant_s', 0.2)
    assert positive.floating_point_range[0].from_value == validation.POSITIVE[0] > 0.0


@pytest.mark.ros
@pytest.mark.slow
def test_run_time_changes_refused_by_range_widened_from_integers(tmp_path, spawned):
    """`ros2 param set` style: out of range and read-only refused, an integer taken as double."""
    import rclpy
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    path = tmp_path / 'ints.yaml'
    path.write_text('/**:\n  ros__parameters:\n    control: {target_k: 410}\n')
    # spawned: killed at teardown even when the node does not end on SIGTERM in time
    proc = spawned.start([sys.executable, '-m', 'thermal_mgmt.nodes.pid_controller',
                          '--ros-args', '--params-file', str(path)],
                         stdout=subprocess.DEVNULL, text=True)
    owned = not rclpy.ok()
    if owned:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('test_graph_params')
    try:
        setter = node.create_client(SetParameters, '/pid_controller/set_parameters')
        getter = node.create_client(GetParameters, '/pid_controller/get_parameters')
        assert setter.wait_for_service(timeout_sec=20)

        def call(client, request):
            future = client.call_async(request)
            rclpy.spin_until_future_complete(node, future, timeout_sec=10)
            return future.result()

        def set_(name, value):
            msg = Parameter(name, value=value).to_parameter_msg()
            return call(setter, SetParameters.Request(parameters=[msg])).results[0]

        target = call(getter, GetParameters.Request(names=['control.target_k'])).values[0]
        assert target.double_value == 410.0       # the file's integer, as a double
        refused = set_('control.pid.kp_kg_k_s', 0.5)
        assert not refused.successful and 'out of range' in refused.reason
        assert not set_('engine.wall_thickness_m', 0.02).successful     # read-only
        assert set_('control.pid.kp_kg_k_s', -2).successful             # integer widened
        kp = call(getter, GetParameters.Request(names=['control.pid.kp_kg_k_s'])).values[0]
        assert kp.double_value == -2.0
    finally:
        node.destroy_node()
        if owned:
            rclpy.shutdown()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0, proc.stderr.read()


@pytest.mark.slow
def test_mechanical_pump_alone_calibrates_on_the_declared_lap():
    """No ratio given: the node calibrates on its lap, whose maximum is then the reference."""
    import re

    from thermal_mgmt.model.lap import load_lap
    from thermal_mgmt.model.params import load_config
    from thermal_mgmt.model.simulate import Simulator
    from thermal_mgmt.paths import default_config_path, default_lap_path
    proc = subprocess.Popen([sys.executable, '-m', 'thermal_mgmt.nodes.mechanical_pump'],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        found = None
        for line in proc.stderr:
            found = re.search(r'calibrated ratio (\S+) kg/s/rpm', line)
            if found:
                break
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=20)
    assert found, 'the node logged no calibrated ratio'
    config = load_config(default_config_path())
    run = Simulator(config, load_lap(default_lap_path())).run(
        'mechanical', ratio=float(found.group(1)))
    # the log's 6 significant digits move the maximum by well under 0.05 K
    assert run.metrics['max_temperature_k'] == pytest.approx(
        config.control.reference_max_temperature_k, abs=0.05)
