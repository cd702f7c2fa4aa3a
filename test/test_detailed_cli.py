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
