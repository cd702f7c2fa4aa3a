"""The plan of a graph run, without ROS: nodes, parameters, layouts, switch schedule, bad input."""
import subprocess
import sys

import pytest
import yaml

from conftest import write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph import plan as planmod
from thermal_mgmt.graph.files import layouts_dir
from thermal_mgmt.graph.options import RunOptions
from thermal_mgmt.graph.plan import GraphPlan


@pytest.fixture(scope='module')
def lap(tmp_path_factory):
    return str(write_test_lap(tmp_path_factory.mktemp('lap') / 'lap.csv', duration_s=20.0))


def make(lap, **kw):
    kw.setdefault('record', False)
    kw.setdefault('laps', 1)
    return GraphPlan(RunOptions(lap_file=lap, **kw))


def test_plan_imports_no_ros():
    code = ('import sys, thermal_mgmt.graph.plan, thermal_mgmt.control.manager; '
            'sys.exit(any(m.split(".")[0] in ("rclpy", "rcl_interfaces", "std_msgs") '
            'for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


def test_lockstep_plan_nodes_and_parameters(lap):
    p = make(lap, controller='pid', lockstep=True, record=True, bag_dir='/nonexistent/b')
    names = [s.name for s in p.nodes]
    # lock-step starts the chosen candidate and the fallback only
    assert names == ['lap_player', 'engine_plant', 'controller_manager', 'pump_actuator',
                     'pid_controller', 'mechanical_pump', 'recorder']
    assert p.steps == 2000 and p.candidates == ['pid', 'mechanical']
    manager = p.tree['controller_manager']['ros__parameters']
    assert manager['candidates'] == ['pid', 'mechanical'] and manager['active'] == 'pid'
    assert manager['fallback'] == 'mechanical'       # from config/graph.yaml
    pid = p.tree['pid_controller']['ros__parameters']
    # the model config's anti-windup, as `simulate` resolves it (test_detailed_cli.py)
    assert pid['control']['pid']['anti_windup'] == p.config.control.pid.anti_windup
    assert pid['lockstep'] is True and pid['candidate'] == 'pid'
    # only the recorder follows /clock in lock-step
    assert p.tree['/**']['ros__parameters']['use_sim_time'] is False
    assert p.tree['recorder']['ros__parameters']['use_sim_time'] is True
    # one process (the lock-step default): the recorder takes what its process publishes
    # without subscribing (nodes.tap) and the nodes take it from the process's bus (nodes.bus),
    # so the start waits for no subscription of the ring's topics
    ends = p.expected_endpoints()
    assert p.layout == 'single' and topics.PUMP_COMMAND in p.handed_to_recorder()
    ring = {topics.PUMP_COMMAND, topics.PUMP_FLOW, topics.HEAD_TEMPERATURE, topics.ENGINE_SPEED,
            topics.ENGINE_FULL_LOAD, topics.candidate_command_topic('pid')}
    assert ring <= p.delivered_in_launcher()
    assert ends[topics.PUMP_COMMAND] == (1, 0)       # manager -> pump, on the bus
    assert ends[topics.candidate_command_topic('pid')] == (1, 0)
    per_node = make(lap, controller='pid', lockstep=True, record=True, bag_dir='/nonexistent/b',
                    processes='per-node')
    ends = per_node.expected_endpoints()
    assert not per_node.handed_to_recorder() and not per_node.delivered_in_launcher()
    assert ends[topics.PUMP_COMMAND] == (1, 2)       # manager -> pump, recorder
    assert ends[topics.candidate_command_topic('pid')] == (1, 2)


def test_realtime_plan_starts_every_candidate(lap):
    p = make(lap, controller='ff_pid')
    assert p.candidates == ['mechanical', 'feedforward', 'pid', 'ff_pid', 'anticyclical']
    assert 'feedforward_controller' in [s.name for s in p.nodes]
    assert p.layout == 'per-node' and len(p.groups) == len(p.nodes)


@pytest.mark.parametrize('kw, needle', [
    ({'controller': 'nonsense'}, 'unknown controller "nonsense"'),
    ({'candidates': ['pid', 'bogus']}, 'unknown candidate "bogus"'),
    ({'target_k': 1200.0}, '--target 1200.0: a temperature in K must be in (250, 1000)'),
    ({'target_coasting_k': 100.0}, '--target-coasting 100.0'),
    ({'rate': 0.0}, '--rate 0.0: must be > 0'),
    ({'laps': 0}, '--laps 0: at least 1'),
    ({'processes': 'nope'}, '--processes nope: no such layout file'),
    ({'processes': 'per-node', 'single_process': True}, 'exclude each other'),
    ({'switches': ['10:pid']}, '--switch needs --lockstep'),
    ({'lockstep': True, 'switches': ['10pid']}, 'expected TIME:STRATEGY'),
    ({'lockstep': True, 'switches': ['ten:pid']}, 'TIME must be a number of seconds'),
    ({'lockstep': True, 'switches': ['10:bogus']}, 'unknown strategy "bogus"'),
    ({'lockstep': True, 'switches': ['25:pid']}, 'after the end of the run'),
    ({'lockstep': True, 'switches': ['5:pid', '4.995:ff_pid']}, 'falls on the step of the prev'),
])
def test_bad_options_are_one_user_error(lap, kw, needle):
    with pytest.raises(UserError) as err:
        make(lap, **kw)
    assert needle in str(err.value) and '\n' not in str(err.value)


def test_switch_schedule_steps_and_candidates(lap):
    """The model's step rule (the first step k with k dt >= TIME), as `simulate --switch`."""
    p = make(lap, controller='mechanical', lockstep=True,
             switches=['12.345:ff_pid', '4.004:pid', '15:mechanical'])
    assert p.schedule == [(401, 'pid'), (1235, 'ff_pid'), (1500, 'mechanical')]
    # every scheduled candidate runs from the start (it tracks until its switch)
    assert set(p.candidates) == {'mechanical', 'pid', 'ff_pid'}
    manager = p.tree['controller_manager']['ros__parameters']
    assert manager['switch_schedule'] == '401:pid,1235:ff_pid,1500:mechanical'
    assert manager['active'] == 'mechanical'
    # the PID candidates know who answers each step
    pid = p.tree['ff_pid_controller']['ros__parameters']
    assert pid['active'] == 'mechanical' and pid['switch_schedule'] == manager['switch_schedule']
    assert p.info['switch_schedule'][1] == {'step': 1235, 'time_s': 12.35, 'to': 'ff_pid'}
    # a switch at TIME 0 replaces the initial controller
    p = make(lap, controller='mechanical', lockstep=True, switches=['0:pid', '5:ff_pid'])
    assert p.initial_active == 'pid' and p.schedule == [(500, 'ff_pid')]
    assert p.tree['controller_manager']['ros__parameters']['active'] == 'pid'


def test_default_layouts():
    """Real time one process per node; lock-step all in one process."""
    assert (planmod.REALTIME_LAYOUT, planmod.LOCKSTEP_LAYOUT) == ('per-node', 'single')


def test_single_process_is_the_short_form(lap):
    p = make(lap, single_process=True)
    assert p.layout == 'single' and p.groups == [] and p.info['single_process']
    assert p.in_launcher == p.nodes


def test_layout_group_in_the_launcher(lap, tmp_path):
    """The group that names graph_launcher runs in the launcher's process."""
    p = make(lap, controller='pid', lockstep=True, processes='lockstep', record=True,
             bag_dir='/nonexistent/b')
    assert [s.name for s in p.in_launcher] == ['lap_player', 'engine_plant', 'controller_manager',
                                               'pump_actuator', 'mechanical_pump',
                                               'pid_controller']
    assert p.info['process_groups'] == [['recorder']] and not p.single_process


@pytest.mark.parametrize('name', sorted(p.stem for p in layouts_dir().glob('*.yaml')))
def test_shipped_layouts_cover_every_run(lap, name):
    """Each shipped layout places every node of the largest and of the smallest run once."""
    for kw in ({'controller': 'ff_pid', 'record': True, 'bag_dir': '/nonexistent/b'},
               {'controller': 'mechanical', 'lockstep': True}):
        p = make(lap, processes=name, **kw)
        placed = [s.name for g in [p.in_launcher] + p.groups for s in g]
        assert sorted(placed) == sorted(s.name for s in p.nodes)


@pytest.mark.parametrize('groups, needle', [
    ('- [lap_player, engine_plant, nonsense]\n', 'unknown node "nonsense"'),
    ('- [lap_player, engine_plant]\n- [engine_plant]\n', 'node "engine_plant" is in two groups'),
    ('- [lap_player, engine_plant, controller_manager, mechanical_pump]\n',
     'node "pump_actuator" of this run is in no group'),
    ('lap_player: 1\n', 'must be a list'),
    ('- lap_player\n', 'group 1 must be a non-empty list of node names'),
    ('- [a\n', 'not valid YAML'),
])
def test_bad_layout_is_one_line(lap, tmp_path, groups, needle):
    path = tmp_path / 'layout.yaml'
    path.write_text(groups)
    with pytest.raises(UserError) as err:
        make(lap, processes=str(path), lockstep=True)
    assert needle in str(err.value) and str(path) in str(err.value)


def test_layout_file_groups(lap, tmp_path):
    path = tmp_path / 'layout.yaml'
    path.write_text(yaml.safe_dump([['lap_player', 'engine_plant', 'pump_actuator'],
                                    ['controller_manager', 'pid_controller', 'ff_pid_controller'],
                                    ['mechanical_pump']]))
    p = make(lap, controller='pid', lockstep=True, processes=str(path))
    assert p.info['process_groups'] == [['lap_player', 'engine_plant', 'pump_actuator'],
                                        ['controller_manager', 'pid_controller'],
                                        ['mechanical_pump']]
