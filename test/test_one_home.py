"""One home for every rule: the literals of a rule appear in its home module only.

The package's string and number constants are read with `ast` (docstrings and comments are
prose, not rules) and each rule below names its home; a literal anywhere else fails the test
with file:line, so a restated name, default or bound cannot come back. The layer rules (the
control layer imports no graph and no node, the nodes import no graph) are checked the same way.
"""
import ast
import re
from pathlib import Path

import yaml

from thermal_mgmt import topics
from thermal_mgmt.control import lockstep, strategies
from thermal_mgmt.graph.options import RunOptions

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'thermal_mgmt'
CONFIG = ROOT / 'config'

STRATEGY_NAMES = set(strategies.CANDIDATES)
NODE_NAMES = set(topics.NODE_NAMES)
PLANT_NAMES = {'lumped', 'detailed'}
ANTI_WINDUP_NAMES = {'conditional', 'back_calculation'}

# rule -> its home (paths relative to the package)
HOMES = {
    'strategy names listed': {'control/strategies.py'},
    'fallback default': {'control/strategies.py'},
    "'/clock'": {'topics.py'},
    'node name': {'topics.py'},
    'plant kind': {'model/plant_kinds.py'},
    'anti-windup mode': {'model/validation.py'},
    'lock-step timing number': {'control/lockstep.py'},
}


def _docstrings(tree):
    """The ids of the Constant nodes that are docstrings."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _str(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _number(node):
    return isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
        and not isinstance(node.value, bool)


def _defaults(tree):
    """(name or None, value node) of every default a module states.

    Function argument defaults, `default=` keywords, class-level annotated fields,
    `declare_parameter(NAME, DEFAULT)` and `mapping.get(KEY, DEFAULT)`.
    """
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args.posonlyargs + node.args.args
            for arg, value in zip(args[len(args) - len(node.args.defaults):], node.args.defaults):
                yield arg.arg, value
            for arg, value in zip(node.args.kwonlyargs, node.args.kw_defaults):
                if value is not None:
                    yield arg.arg, value
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.AnnAssign) and item.value is not None \
                        and isinstance(item.target, ast.Name):
                    yield item.target.id, item.value
        elif isinstance(node, ast.Call):
            func = node.func
            attr = func.attr if isinstance(func, ast.Attribute) else None
            for kw in node.keywords:
                if kw.arg == 'default':
                    yield None, kw.value
                elif kw.arg and ('timeout' in kw.arg or 'lookahead' in kw.arg):
                    yield kw.arg, kw.value
            if attr == 'declare_parameter' and len(node.args) > 1:
                yield _str(node.args[0]), node.args[1]
            if attr == 'get' and len(node.args) > 1:
                yield _str(node.args[0]), node.args[1]


def findings(path):
    """(rule, line) of every literal of a rule in one module."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    docs = _docstrings(tree)
    found = []
    subscripts = {id(n.slice) for n in ast.walk(tree) if isinstance(n, ast.Subscript)}
    for node in ast.walk(tree):
        text = _str(node)
        if text is not None and id(node) not in docs:
            if text == topics.CLOCK:
                found.append(("'/clock'", node.lineno))
            if text.lstrip('/') in NODE_NAMES:
                found.append(('node name', node.lineno))
            if (text in PLANT_NAMES or text == 'fmu:') and id(node) not in subscripts:
                found.append(('plant kind', node.lineno))
            if text in ANTI_WINDUP_NAMES:
                found.append(('anti-windup mode', node.lineno))
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            names = [_str(e) for e in node.elts]
            if len(names) >= 2 and all(n in STRATEGY_NAMES for n in names):
                found.append(('strategy names listed', node.lineno))
        if isinstance(node, ast.Compare) and any(
                isinstance(side, (ast.Name, ast.Attribute)) and 'ahead' in ast.unparse(side)
                for side in [node.left]) and any(_number(c) for c in node.comparators):
            found.append(('lock-step timing number', node.lineno))
    for name, value in _defaults(tree):
        if _str(value) == strategies.FALLBACK:
            found.append(('fallback default', value.lineno))
        if name and ('lockstep_timeout' in name or 'lookahead' in name) and _number(value):
            found.append(('lock-step timing number', value.lineno))
    return found


def test_each_rule_lives_in_its_home_only():
    misplaced = []
    for path in sorted(PACKAGE.rglob('*.py')):
        relative = path.relative_to(PACKAGE).as_posix()
        for rule, line in findings(path):
            if relative not in HOMES[rule]:
                misplaced.append((relative, line, rule))
    misplaced = [f'thermal_mgmt/{relative}:{line}: {rule} (its home: '
                 f'{", ".join(sorted(HOMES[rule]))})'
                 for relative, line, rule in sorted(misplaced)]
    assert not misplaced, '\n'.join(['a rule restated outside its home:'] + misplaced)


def test_the_check_finds_a_restated_rule(tmp_path):
    """The check itself: each kind of restatement is found (else the test above proves nothing)."""
    source = tmp_path / 'restated.py'
    source.write_text(
        "CLOCK = '/clock'\n"
        "PIDS = ('pid', 'ff_pid')\n"
        "def make(kind='lumped', fallback='mechanical'):\n"
        "    node.declare_parameter('lockstep_timeout_s', 0.5)\n"
        "    if ahead < 2:\n"
        "        return section.get('fallback', 'mechanical'), 'engine_plant', 'conditional'\n",
        encoding='utf-8')
    assert sorted(findings(source)) == sorted([
        ("'/clock'", 1), ('strategy names listed', 2), ('plant kind', 3),
        ('fallback default', 3), ('lock-step timing number', 4), ('lock-step timing number', 5),
        ('fallback default', 6), ('node name', 6), ('anti-windup mode', 6)])


def test_config_does_not_restate_the_control_defaults():
    """config/graph.yaml sets node parameters; it does not restate the control layer's rules."""
    graph = yaml.safe_load((CONFIG / 'graph.yaml').read_text(encoding='utf-8'))
    restated = []
    for node, section in graph.items():
        params = section.get('ros__parameters', {})
        for key in ('lockstep_timeout_s', 'lookahead_steps', 'fallback'):
            if key in params:
                restated.append(f'config/graph.yaml: {node}.{key}')
        if isinstance(params.get('control'), dict) and 'anti_windup' in params['control'].get(
                'pid', {}):
            restated.append(f'config/graph.yaml: {node}.control.pid.anti_windup (the model '
                            f'config\'s, for simulate and run alike)')
    assert not restated, restated


def test_run_options_defaults_are_the_parsers():
    """`run`'s argparse defaults are RunOptions' own (their one home)."""
    from thermal_mgmt.cli import build_parser
    parser = build_parser()
    run = next(a for a in parser._subparsers._group_actions[0].choices.values()
               if a.prog.endswith(' run'))
    fields = {'max_bag_duration': 'max_bag_duration_s', 'foxglove': 'foxglove_port'}
    defaults = RunOptions()
    compared = 0
    for action in run._actions:
        field = fields.get(action.dest, action.dest)
        if hasattr(defaults, field) and action.default is not None \
                and not isinstance(action.default, bool):
            assert action.default == getattr(defaults, field), action.dest
            compared += 1
    assert compared >= 10


def test_the_layers_import_downwards():
    """control imports neither graph nor nodes nor model; the nodes import no graph."""
    wrong = []
    for path in sorted(PACKAGE.rglob('*.py')):
        relative = path.relative_to(PACKAGE).as_posix()
        part = relative.split('/')[0]
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                target = re.match(r'thermal_mgmt\.(\w+)', name)
                target = target and target.group(1)
                if part == 'control' and target not in (None, 'control', 'errors', 'topics'):
                    wrong.append(f'thermal_mgmt/{relative}:{node.lineno}: imports {name}')
                if part == 'nodes' and target == 'graph':
                    wrong.append(f'thermal_mgmt/{relative}:{node.lineno}: imports {name}')
    assert not wrong, '\n'.join(wrong)


def test_the_lookahead_bound_is_one_rule():
    """The plan and the lap player accept and refuse the same lookaheads."""
    bound = 2 * lockstep.CLOCK_EVERY_STEPS
    assert lockstep.check_lookahead(bound + 1, 'x') == bound + 1
    assert lockstep.LOOKAHEAD_STEPS > bound
    for bad in (bound, 2, True, 40.0):
        try:
            lockstep.check_lookahead(bad, 'x')
        except Exception as exc:   # noqa: BLE001 - UserError, one line
            assert f'must be an integer > {bound}' in str(exc)
        else:
            raise AssertionError(f'{bad!r} accepted')


def _imported_modules(path, modules):
    """The package's modules `path` imports (at the top or inside a function)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                full = f'{node.module}.{alias.name}'
                found.add(full if full in modules else node.module)
    return found & set(modules)


def test_no_two_modules_import_each_other():
    """A file circle (a imports b, b imports a, even lazily) means one job in two files."""
    modules = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
        modules['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    imports = {name: _imported_modules(path, modules) for name, path in modules.items()}
    circles = sorted(f'{a} <-> {b}' for a in imports for b in imports[a]
                     if a < b and a in imports[b])
    assert not circles, circles
