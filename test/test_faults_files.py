"""Bad input files from a property-based generator (hypothesis): params files, layouts, laps.

Each generated file is read the way the commands read it (`load_config`, the graph plan with
`--graph-config` / `--processes FILE`, `load_lap`): it is accepted, or rejected with a UserError
whose text is one line naming the file and the key, group or line at fault; any other exception
is a traceback the user would see. A rejected file also goes through the CLI once (`simulate
--config`, `simulate --lap`, `run --processes`, `run --graph-config`): exit 2, one line on stderr.
Seeded (derandomized) and kept to a few dozen examples each, so the suite is reproducible and
these take seconds.
"""
import contextlib
import copy
import io
import re
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from thermal_mgmt.cli import main as cli_main
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.files import default_graph_config, read_layout
from thermal_mgmt.graph.names import known_nodes
from thermal_mgmt.graph.options import RunOptions
from thermal_mgmt.graph.plan import GraphPlan
from thermal_mgmt.model.lap import HEADER, LOAD_STATES, load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path

SETTINGS = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
# a graph plan calibrates the mechanical pump on the lap (about a second): fewer of those
PLAN_SETTINGS = settings(SETTINGS, max_examples=12)
CLI_CHECKS = 4   # rejected files per test that also go through the CLI (each imports it all)
MODEL_TREE = yaml.safe_load(default_config_path().read_text())
GRAPH_TREE = yaml.safe_load(default_graph_config().read_text())
LAP_TEXT = default_lap_path().read_text()


def _leaf_paths(tree, prefix=()):
    """Every key path of a nested mapping (to mappings and leaves alike)."""
    out = []
    for key, value in tree.items():
        out.append(prefix + (key,))
        if isinstance(value, dict):
            out.extend(_leaf_paths(value, prefix + (key,)))
    return out


BAD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.floats(allow_nan=True), max_size=4), st.dictionaries(
        st.text(max_size=6), st.integers(), max_size=2))


@st.composite
def mutated_tree(draw, tree):
    """(YAML text, key at fault or None) of one mutation of `tree`."""
    tree = copy.deepcopy(tree)
    path = draw(st.sampled_from(_leaf_paths(tree)))
    parent = tree
    for key in path[:-1]:
        parent = parent[key]
    kind = draw(st.sampled_from(['value', 'delete', 'extra']))
    if kind == 'value':
        parent[path[-1]] = draw(BAD_VALUES)
        key = path[-1]
    elif kind == 'delete':
        del parent[path[-1]]
        key = path[-1]
    else:
        key = draw(st.from_regex(r'[a-z][a-z_]{2,12}', fullmatch=True))
        if key in parent:
            return yaml.safe_dump(tree), None
        parent[key] = draw(BAD_VALUES)
    return yaml.safe_dump(tree, allow_unicode=True), str(key)


@st.composite
def damaged_text(draw, text):
    """(text, None): `text` cut, spliced or sprinkled with characters."""
    kind = draw(st.sampled_from(['cut', 'splice', 'garbage']))
    at = draw(st.integers(min_value=0, max_value=len(text)))
    if kind == 'cut':
        return text[:at], None
    if kind == 'splice':
        return text[:at] + draw(st.text(min_size=1, max_size=20)) + text[at:], None
    return draw(st.text(max_size=200)), None


def _write(text, suffix):
    f = tempfile.NamedTemporaryFile('w', suffix=suffix, delete=False, encoding='utf-8')
    with f:
        f.write(text)
    return Path(f.name)


def _check_error(exc, path, key):
    message = str(exc)
    assert '\n' not in message.strip(), message
    assert str(path) in message, message
    if key is not None:
        assert key in message, (key, message)


def _cli_one_line(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli_main(argv)
    lines = err.getvalue().strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, lines)
    assert lines[0].startswith(f'thermal-mgmt {argv[0]}: error: ')


_cli_checked = {}


def _through_cli(name):
    """True for the first CLI_CHECKS rejected files of test `name`."""
    _cli_checked[name] = _cli_checked.get(name, 0) + 1
    return _cli_checked[name] <= CLI_CHECKS


def _reads_or_one_line(read, text, key, suffix, cli, name):
    path = _write(text, suffix)
    try:
        try:
            read(path)
        except UserError as exc:
            _check_error(exc, path, key)
            if _through_cli(name):
                _cli_one_line(cli(path))
    finally:
        path.unlink()


@pytest.mark.slow
@SETTINGS
@given(st.one_of(mutated_tree(MODEL_TREE), damaged_text(default_config_path().read_text())))
def test_bad_params_files(case):
    text, key = case
    _reads_or_one_line(load_config, text, key, '.yaml',
                       lambda p: ['simulate', '--strategy', 'pid', '--config', str(p)], 'params')


def _plan(**options):
    return GraphPlan(RunOptions(lockstep=True, record=False, **options))


@pytest.mark.slow
@PLAN_SETTINGS
@given(st.one_of(mutated_tree(GRAPH_TREE), damaged_text(default_graph_config().read_text())))
def test_bad_graph_params_files(case):
    text, key = case
    _reads_or_one_line(lambda p: _plan(graph_config=str(p)), text, key, '.yaml',
                       lambda p: ['run', '--lockstep', '--no-bag', '--graph-config', str(p)],
                       'graph')


NODE_NAMES = sorted(known_nodes())


@pytest.fixture(scope='module')
def lockstep_nodes():
    """The nodes of a lock-step run (what `run --lockstep --processes FILE` lays out)."""
    return _plan().nodes
LAYOUT_ITEMS = st.one_of(st.sampled_from(NODE_NAMES), st.text(max_size=8), st.integers(),
                         st.none())


@SETTINGS
@given(case=st.one_of(
    st.lists(st.lists(LAYOUT_ITEMS, max_size=6), max_size=5).map(
        lambda groups: (yaml.safe_dump(groups, allow_unicode=True), None)),
    st.permutations(NODE_NAMES).flatmap(lambda names: st.integers(
        min_value=0, max_value=len(names)).map(
        lambda cut: (yaml.safe_dump([list(names[:cut]), list(names[cut:])]), None))),
    damaged_text(yaml.safe_dump([NODE_NAMES]))))
def test_bad_layout_files(lockstep_nodes, case):
    text, key = case
    _reads_or_one_line(lambda p: read_layout(p, lockstep_nodes), text, key, '.yaml',
                       lambda p: ['run', '--lockstep', '--no-bag', '--processes', str(p)],
                       'layout')


LAP_CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                      st.sampled_from(sorted(LOAD_STATES)), st.text(max_size=6), st.just(''))


@st.composite
def bad_lap(draw):
    """A lap CSV: the shipped one with rows changed, cut or spliced, or rows of random cells."""
    lines = LAP_TEXT.splitlines()
    kind = draw(st.sampled_from(['cell', 'rows', 'text']))
    if kind == 'text':
        return draw(damaged_text(LAP_TEXT))[0]
    if kind == 'rows':
        rows = draw(st.lists(st.lists(LAP_CELLS, min_size=1, max_size=4), max_size=6))
        return '\n'.join([','.join(HEADER)] + [','.join(r) for r in rows]) + '\n'
    data = [i for i, line in enumerate(lines) if line and not line.startswith('#')][1:]
    row = draw(st.sampled_from(data))
    cells = lines[row].split(',')
    cells[draw(st.integers(0, len(cells) - 1))] = draw(LAP_CELLS)
    lines[row] = ','.join(cells)
    return '\n'.join(lines) + '\n'


@SETTINGS
@given(bad_lap())
def test_bad_lap_files(text):
    path = _write(text, '.csv')
    try:
        try:
            load_lap(path)
        except UserError as exc:
            message = str(exc)
            assert '\n' not in message.strip(), message
            # names the file and, for a bad row or header, its line
            assert re.match(rf'{re.escape(str(path))}(:\d+)?: ', message), message
            if _through_cli('lap'):
                _cli_one_line(['simulate', '--strategy', 'pid', '--lap', str(path)])
    finally:
        path.unlink()
