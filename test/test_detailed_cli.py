"""`--plant detailed` options: bad input is one line naming the key, exit 2 (no run needed)."""
import pytest
import yaml

from thermal_mgmt.cli import main
from thermal_mgmt.model.detailed.plant import default_detailed_path


def _run(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize('command', [['simulate', '--strategy', 'pid'],
                                     ['sweep', '--strategy', 'pid', '--targets', '400:420:10']])
def test_detailed_options_need_the_detailed_plant(capsys, command):
    code, err = _run(capsys, command + ['--mesh-refine', '2'])
    assert code == 2 and err.count('\n') == 0
    assert '--mesh-refine: only with --plant detailed' in err


def test_bad_mesh_refine_names_the_key(capsys):
    code, err = _run(capsys, ['simulate', '--strategy', 'pid', '--plant', 'detailed',
                              '--mesh-refine', '0'])
    assert code == 2 and err.count('\n') == 0
    assert 'detailed.mesh.refine = 0: must be an integer in 1..8' in err


def test_bad_material_names_the_key(capsys, tmp_path):
    with open(default_detailed_path(), encoding='utf-8') as stream:
        tree = yaml.safe_load(stream)
    tree['/**']['ros__parameters']['detailed']['materials']['valve']['conductivity_w_m_k'] = -3
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    code, err = _run(capsys, ['montecarlo', '--samples', '2', '--target', '407', '--out',
                              str(tmp_path / 'mc'), '--plant', 'detailed', '--detailed-config',
                              str(path)])
    assert code == 2 and err.count('\n') == 0
    assert 'detailed.materials.valve.conductivity_w_m_k = -3: must be a number' in err


# ----------------------------------------------------------------------------- one default
@pytest.mark.parametrize('given', [None, 'conditional'])
def test_simulate_and_run_resolve_one_anti_windup(tmp_path, given):
    """The same command line: `simulate` and `run` resolve the same anti-windup, by default the
    model config's, which both `--help`s name."""
    from conftest import write_test_lap
    from thermal_mgmt import paths
    from thermal_mgmt.cli import build_parser
    from thermal_mgmt.cli.common import ANTI_WINDUP_HELP, load_inputs
    from thermal_mgmt.graph.options import RunOptions
    from thermal_mgmt.graph.plan import GraphPlan
    from thermal_mgmt.model.params import load_config

    lap = str(write_test_lap(tmp_path / 'lap.csv', duration_s=20.0))
    option = [] if given is None else ['--anti-windup', given]
    parser = build_parser()
    offline = parser.parse_args(['simulate', '--strategy', 'ff_pid', '--plant', 'detailed',
                                 '--target', '430', '--lap', lap, *option])
    graph = parser.parse_args(['run', '--controller', 'ff_pid', '--plant', 'detailed',
                               '--target', '430', '--lap', lap, *option])
    simulate_mode = load_inputs(offline)[0].control.pid.anti_windup
    plan = GraphPlan(RunOptions(lap_file=lap, controller='ff_pid', target_k=graph.target,
                                anti_windup=graph.anti_windup, laps=1, record=False))
    shipped = load_config(paths.default_config_path()).control.pid.anti_windup
    assert simulate_mode == plan.anti_windup == (given or shipped)
    node = plan.tree['ff_pid_controller']['ros__parameters']
    assert node['control']['pid']['anti_windup'] == simulate_mode
    assert f'shipped {shipped} ' in ANTI_WINDUP_HELP
    for command in ('simulate', 'run'):
        sub = parser._subparsers._group_actions[0].choices[command]
        helps = [a.help for a in sub._actions if '--anti-windup' in a.option_strings]
        assert helps == [ANTI_WINDUP_HELP], command
