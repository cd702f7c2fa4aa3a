"""The ament_python package: package.xml format 3, setup.py entry points, installed data."""
import importlib
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import entry_points

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ('lap_player', 'engine_plant', 'pump_actuator', 'feedforward_controller', 'pid_controller',
         'mechanical_pump', 'controller_manager', 'recorder')


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == 'thermal_mgmt'
    for tag in ('version', 'description', 'maintainer', 'license'):
        assert root.findtext(tag), tag
    assert root.find('export/build_type').text == 'ament_python'
    depends = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'sensor_msgs', 'diagnostic_msgs'} <= depends
    assert (ROOT / 'resource' / 'thermal_mgmt').exists()


def test_every_node_is_a_console_script_with_main():
    scripts = {ep.name: ep.value for ep in entry_points(group='console_scripts')}
    assert scripts['thermal-mgmt'] == 'thermal_mgmt.cli:console'
    for node in NODES:
        assert scripts[node] == f'thermal_mgmt.nodes.{node}:main'
        assert callable(importlib.import_module(f'thermal_mgmt.nodes.{node}').main)


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    text = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/thermal_mgmt' in text
    assert 'install_scripts=$base/lib/thermal_mgmt' in text


@pytest.mark.slow
def test_model_package_has_no_ros_import():
    """One source of truth usable without ROS: importing every model module in a fresh
    interpreter loads no rclpy, rcl* or message package."""
    code = ('import importlib, pkgutil, sys\n'
            'import thermal_mgmt.model as m\n'
            'for info in pkgutil.walk_packages(m.__path__, m.__name__ + "."):\n'
            '    importlib.import_module(info.name)\n'
            'print(" ".join(sorted(n for n in sys.modules if n.split(".")[0].startswith("rcl")'
            ' or n.split(".")[0].endswith(("_msgs", "_interfaces")))))')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == []
