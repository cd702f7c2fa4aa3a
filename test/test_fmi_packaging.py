"""Packaging: Python 3.11, the optional libraries as bounded extras that the set-up installs, and
the core working without them (the subcommands that need one say which extra, in one line)."""
import ast
import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import write_test_lap
from thermal_mgmt.cli import OPTIONAL_EXTRAS

ROOT = Path(__file__).resolve().parents[1]
# a fresh interpreter in which the optional libraries cannot be imported, running the CLI
WITHOUT_EXTRAS = """
import importlib.abc, sys
BLOCKED = set(sys.argv[1].split(','))
class Blocked(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named '{name}'", name=name)
sys.meta_path.insert(0, Blocked())
from thermal_mgmt.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _setup_kwargs():
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, 'id', '') == 'setup')
    return {k.arg: k.value for k in call.keywords}


def _requirement_name(text):
    return re.split(r'[<>=\[!~ ]', text, maxsplit=1)[0].lower()


def test_python_and_extras_with_upper_bounds():
    kwargs = _setup_kwargs()
    assert ast.literal_eval(kwargs['python_requires']) == '>=3.11,<3.12'
    extras = ast.literal_eval(kwargs['extras_require'])
    assert {'test', 'fmi', 'export', 'cluster', 'live'} <= set(extras)
    core = ast.literal_eval(kwargs['install_requires'])
    for requirement in core + [r for name, rs in extras.items() if name != 'test' for r in rs]:
        assert '<' in requirement, f'{requirement}: no upper bound'


def test_every_optional_library_is_in_its_extra_not_the_core():
    """The library's own distribution (importlib.metadata) is listed in the extra the CLI names."""
    kwargs = _setup_kwargs()
    extras = ast.literal_eval(kwargs['extras_require'])
    core = {_requirement_name(r) for r in ast.literal_eval(kwargs['install_requires'])}
    distributions = importlib.metadata.packages_distributions()
    for module, extra in OPTIONAL_EXTRAS.items():
        names = {d.lower() for d in distributions[module]}
        assert names & {_requirement_name(r) for r in extras[extra]}, (module, extra)
        assert not names & core, module


def test_setup_venv_installs_every_extra():
    script = (ROOT / 'tools' / 'setup_venv.sh').read_text(encoding='utf-8')
    installed = set(re.search(r"-e '\.\[([a-z,]+)\]'", script).group(1).split(','))
    assert installed == set(ast.literal_eval(_setup_kwargs()['extras_require']))


def _without(blocked, *args):
    return subprocess.run([sys.executable, '-c', WITHOUT_EXTRAS, ','.join(blocked),
                           *map(str, args)], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_core_commands_run_without_the_extras(tmp_path):
    lap = write_test_lap(tmp_path / 'lap.csv')
    proc = _without(OPTIONAL_EXTRAS, 'simulate', '--strategy', 'pid', '--lap', lap, '--laps', 1,
                    '--json')
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = _without(OPTIONAL_EXTRAS, 'bag', 'info', ROOT / 'bags' / 'sample_lap')
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = _without(OPTIONAL_EXTRAS, 'bag', 'export', ROOT / 'bags' / 'sample_lap',
                    '-o', tmp_path / 'lap.csv.out', '--format', 'csv',
                    '--topics', '/engine/speed')
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.parametrize('blocked, args, extra', [
    (('dask', 'distributed'), ('montecarlo', '--samples', 2, '--seed', 1, '--target', 407,
                               '--scheduler', 'tcp://127.0.0.1:9', '--out', '{tmp}/mc'),
     'cluster'),
    (('pythonfmu',), ('fmu', 'export', '-o', '{tmp}/x.fmu'), 'fmi'),
    (('fmpy',), ('simulate', '--strategy', 'pid', '--plant', 'fmu:{tmp}/x.fmu'), 'fmi'),
    (('asammdf',), ('bag', 'export', ROOT / 'bags' / 'sample_lap', '-o', '{tmp}/x.mf4'),
     'export'),
    (('foxglove',), ('play', ROOT / 'bags' / 'sample_lap', '--foxglove', 0), 'live'),
])
def test_a_missing_extra_is_one_line(tmp_path, blocked, args, extra):
    args = [str(a).replace('{tmp}', str(tmp_path)) for a in args]
    proc = _without(blocked, *args)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f".[{extra}]" in lines[0], proc.stderr
