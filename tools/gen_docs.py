"""Generate the tables of docs/ from the code, so the docs cannot drift from it.

Blocks between `<!-- generated:NAME -->` and `<!-- end generated:NAME -->` in docs/*.md are
rewritten from:

- `topics`: the topic constants of thermal_mgmt/topics.py (their comments say type and unit) and
  every `create_publisher` / `create_subscription` call in the package that names one of them;
- `node-parameters`: every `declare_parameter('name', default[, ParameterDescriptor(...)])` call
  in the package, by node class;
- `graph-config`: the node sections of config/graph.yaml, with their comments;
- `model-parameters`: the `/**` section of config/thermal_mgmt.yaml, with their comments and
  their bounds (`thermal_mgmt.model.validation.bounds`, imported: it is pure Python);
- `layering`: the imports between the package's parts, as a Mermaid graph;
- `help-COMMAND` (`help-run`, `help-bag-info`): what `thermal-mgmt COMMAND --help` prints;
- `commands`: every subcommand of `thermal-mgmt`, its one-line help and whether it takes --json;
- `metric-keys`: the metrics schema (`model/metrics.py` METRIC_KEYS, BOILING_KEY) and the timing
  keys of a real-time bag (`analysis.py` TIMING_KEYS).

Measurement pages: every `bench/results/AREA.json` (written by the benchmarks' `--record`, with
the machine, date and commit of each run) becomes `docs/measured_AREA.md`, a page that says in
its first line that it is generated; nothing of it is typed by hand.

The code is read (ast), not imported, except the CLI's parser for `help-*` and the model's
bounds (no ROS is started).
Usage:
`python tools/gen_docs.py` rewrites the blocks; `--check` only reports stale ones (exit 1).
"""
import argparse
import ast
import re
import sys
import tokenize
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'thermal_mgmt'
DOCS = ROOT / 'docs'
_BLOCK = re.compile(r'(<!-- generated:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated:'
                    r'(?P=name) -->)', re.S)


# ----------------------------------------------------------------------------- source reading
class Module:
    """One parsed module: its tree, its comments by line, its imports and module constants."""

    def __init__(self, path):
        self.path = path
        self.name = '.'.join(path.relative_to(ROOT).with_suffix('').parts)
        if self.name.endswith('.__init__'):
            self.name = self.name[:-len('.__init__')]
        self.text = path.read_text(encoding='utf-8')
        self.tree = ast.parse(self.text)
        self.comments = {}
        with path.open('rb') as stream:
            for tok in tokenize.tokenize(stream.readline):
                if tok.type == tokenize.COMMENT:
                    self.comments[tok.start[0]] = tok.string.lstrip('#').strip()
        self.modules = {}      # local alias -> module name (import x.y as z, from x import y)
        self.names = {}        # local alias -> (module name, name) (from x.y import name)
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    self.modules[alias.asname or alias.name.split('.')[0]] = (
                        alias.name if alias.asname else alias.name.split('.')[0])
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:
                    local = alias.asname or alias.name
                    self.modules.setdefault(local, f'{node.module}.{alias.name}')
                    self.names[local] = (node.module, alias.name)
        self.constants = {}
        for node in self.tree.body:
            if isinstance(node, ast.Assign) and len(node.targets) == 1 \
                    and isinstance(node.targets[0], ast.Name):
                self.constants[node.targets[0].id] = node.value

    def imported_type(self, expr):
        """`pkg/msg/Type` of a message class expression, or its source text."""
        if isinstance(expr, ast.Name) and expr.id in self.names:
            module, name = self.names[expr.id]
            return module.replace('.msg', '').replace('.', '/') + '/' + name
        return ast.unparse(expr)


def read_package():
    """{module name: Module} of every module of the package."""
    return {m.name: m for m in (Module(p) for p in sorted(PACKAGE.rglob('*.py')))}


class Resolver:
    """Resolves an expression to a topic name or a constant across the package's modules."""

    def __init__(self, modules):
        self.modules = modules
        topics = modules['thermal_mgmt.topics']
        # functions of topics.py that build a topic name: their f-string with <arg> holes
        self.patterns = {}
        for node in topics.tree.body:
            if isinstance(node, ast.FunctionDef):
                for ret in ast.walk(node):
                    if isinstance(ret, ast.Return) and isinstance(ret.value, ast.JoinedStr):
                        self.patterns[node.name] = ''.join(
                            part.value if isinstance(part, ast.Constant)
                            else f'<{ast.unparse(part.value)}>' for part in ret.value.values)

    def value(self, module, expr, depth=0):
        """The constant value of `expr` in `module` (str/number/bool), or None."""
        if depth > 8:
            return None
        if isinstance(expr, ast.Constant):
            return expr.value
        if isinstance(expr, ast.Name):
            if expr.id in module.constants:
                return self.value(module, module.constants[expr.id], depth + 1)
            if expr.id in module.names:
                source, name = module.names[expr.id]
                other = self.modules.get(source)
                if other and name in other.constants:
                    return self.value(other, other.constants[name], depth + 1)
            return None
        if isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name):
            other = self.modules.get(module.modules.get(expr.value.id, ''))
            if other and expr.attr in other.constants:
                return self.value(other, other.constants[expr.attr], depth + 1)
            return None
        if isinstance(expr, ast.Call):
            func = expr.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)
            return self.patterns.get(name)
        return None


def _node_name(cls, resolver, module):
    """The default `node_name` of a node class's __init__ (a constant, e.g. topics.X), or None."""
    for item in cls.body:
        if isinstance(item, ast.FunctionDef) and item.name == '__init__':
            args = item.args.args + item.args.kwonlyargs
            defaults = ([None] * (len(item.args.args) - len(item.args.defaults))
                        + list(item.args.defaults) + list(item.args.kw_defaults))
            for arg, default in zip(args, defaults):
                if arg.arg == 'node_name' and default is not None:
                    value = resolver.value(module, default)
                    return value if isinstance(value, str) else None
    return None


def _classes(module, resolver):
    """(class node, node name) of every class of a module, methods searched inside."""
    return [(node, _node_name(node, resolver, module)) for node in ast.walk(module.tree)
            if isinstance(node, ast.ClassDef)]


def _cell(text):
    return str(text).replace('|', '\\|').replace('\n', ' ')


def _short(module_name):
    return module_name.removeprefix('thermal_mgmt.')


# ----------------------------------------------------------------------------- topics
def _endpoint_kind(call):
    """The kind of endpoint a call creates: 'pub', 'sub', 'helper' or None.

    'pub'/'sub': create_publisher/create_subscription(type, topic, ...); 'helper': a publisher
    class of the package called as XxxPublisher(node, topic).
    """
    if not isinstance(call, ast.Call) or len(call.args) < 2:
        return None
    func = call.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
    if name == 'create_publisher':
        return 'pub'
    if name == 'create_subscription':
        return 'sub'
    return 'helper' if name.endswith('Publisher') and name[:1].isupper() else None


def topics_table(modules):
    """The topic table: topics.py's constants and who publishes and subscribes each."""
    topics = modules['thermal_mgmt.topics']
    resolver = Resolver(modules)
    rows = {}
    for node in topics.tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) \
                and isinstance(node.value.value, str) and node.value.value.startswith('/'):
            rows[node.value.value] = {'const': node.targets[0].id,
                                      'meaning': topics.comments.get(node.lineno, ''),
                                      'types': set(), 'pubs': set(), 'subs': set()}
    for func in (n for n in topics.tree.body if isinstance(n, ast.FunctionDef)):
        if func.name in resolver.patterns:
            doc = (ast.get_docstring(func) or '').split('\n')[0]
            rows[resolver.patterns[func.name]] = {'const': f'{func.name}()', 'meaning': doc,
                                                  'types': set(), 'pubs': set(), 'subs': set()}
    for module in modules.values():
        for cls, node_name in _classes(module, resolver) or [(module.tree, None)]:
            for call in ast.walk(cls):
                kind = _endpoint_kind(call)
                if kind is None:
                    continue
                topic = resolver.value(module, call.args[1])
                if isinstance(topic, str) and topic.startswith('~/') and node_name:
                    topic = f'/{node_name}/{topic[2:]}'
                if topic not in rows:
                    continue
                row = rows[topic]
                if kind != 'helper':
                    row['types'].add(module.imported_type(call.args[0]))
                row['subs' if kind == 'sub' else 'pubs'].add(_short(module.name))
    lines = ['| topic | type | unit, meaning (topics.py) | published in | subscribed in |',
             '|---|---|---|---|---|']
    for topic, row in rows.items():
        declared = row['meaning'].split(',')[0].split(' ')[0]
        types = ', '.join(sorted(t for t in row['types'] if '/' in t)) or (
            declared if '/' in declared else '-')
        lines.append(f'| `{topic}` | {types} | {_cell(row["meaning"])} | '
                     f'{", ".join(sorted(row["pubs"])) or "-"} | '
                     f'{", ".join(sorted(row["subs"])) or "-"} |')
    return '\n'.join(lines) + '\n'


# ----------------------------------------------------------------------------- parameters
def _descriptor_text(descriptor, func):
    """Description and ranges of a ParameterDescriptor(...) expression (or a local name of one)."""
    if isinstance(descriptor, ast.Name):
        for node in ast.walk(func):
            if isinstance(node, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == descriptor.id for t in node.targets):
                descriptor = node.value
    if not isinstance(descriptor, ast.Call):
        return ''
    parts = []
    for kw in descriptor.keywords:
        if kw.arg == 'description' and isinstance(kw.value, ast.Constant):
            parts.append(str(kw.value.value))
        elif kw.arg in ('floating_point_range', 'integer_range'):
            for rng in ast.walk(kw.value):
                if isinstance(rng, ast.Call):
                    bounds = {k.arg: ast.unparse(k.value).removeprefix('math.')
                              .removeprefix('common.') for k in rng.keywords}
                    if bounds.get('from_value') == 'ulp(0.0)' and bounds.get('to_value') == 'inf':
                        parts.append('range > 0')
                    elif 'from_value' in bounds or 'to_value' in bounds:
                        parts.append(f'range {bounds.get("from_value", "?")}..'
                                     f'{bounds.get("to_value", "?")}')
        elif kw.arg == 'read_only' and isinstance(kw.value, ast.Constant) and kw.value.value:
            parts.append('read-only')
        elif kw.arg == 'dynamic_typing' and isinstance(kw.value, ast.Constant) and kw.value.value:
            parts.append('any type')
    return '; '.join(parts)


def _type_text(resolver, module, expr):
    """The ROS type rclpy infers from a default: bool, integer, double, string, or an array."""
    if isinstance(expr, (ast.List, ast.Call)) and getattr(expr.func if isinstance(expr, ast.Call)
                                                          else None, 'id', '') == 'list':
        return 'string array'
    value = resolver.value(module, expr)
    if isinstance(expr, ast.Call) and getattr(expr.func, 'id', '') == 'str':
        value = ''
    names = ((bool, 'bool'), (int, 'integer'), (float, 'double'), (str, 'string'))
    return next((name for kind, name in names if isinstance(value, kind)), '-')


def _default_text(resolver, module, expr):
    value = resolver.value(module, expr)
    if value is not None and not isinstance(expr, ast.Call):
        return repr(value)
    return ast.unparse(expr)


def _declaring_functions(modules, module, cls):
    """A class's methods and the module-level functions they call, e.g. `helper(self)`.

    Such a helper may declare parameters for the node (lap_player.declare_lap_parameters).
    """
    methods = [f for f in cls.body if isinstance(f, ast.FunctionDef)]
    helpers = []
    for call in (c for f in methods for c in ast.walk(f)):
        if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name)):
            continue
        source, name = module.names.get(call.func.id, (module.name, call.func.id))
        other = modules.get(source)
        helpers += [f for f in (other.tree.body if other else ())
                    if isinstance(f, ast.FunctionDef) and f.name == name and f not in helpers]
    return methods + helpers


def parameter_table(modules):
    """Every literally named parameter the package's classes declare, by class."""
    resolver = Resolver(modules)
    lines = ['| node | module | parameter | type | default | description; range |',
             '|---|---|---|---|---|---|']
    for module in modules.values():
        for cls, node_name in _classes(module, resolver):
            for func in _declaring_functions(modules, module, cls):
                for call in ast.walk(func):
                    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                            and call.func.attr == 'declare_parameter' and call.args
                            and isinstance(call.args[0], ast.Constant)):
                        continue
                    default = (_default_text(resolver, module, call.args[1])
                               if len(call.args) > 1 else '-')
                    descriptor = call.args[2] if len(call.args) > 2 else next(
                        (k.value for k in call.keywords if k.arg == 'descriptor'), None)
                    owner = node_name or f'every {cls.name}'
                    lines.append(f'| {_cell(owner)} | {_short(module.name)} | '
                                 f'`{call.args[0].value}` | '
                                 f'{_type_text(resolver, module, call.args[1])} | '
                                 f'`{_cell(default)}` | '
                                 f'{_cell(_descriptor_text(descriptor, func)) or "-"} |')
    return '\n'.join(lines) + '\n'


# ----------------------------------------------------------------------------- YAML files
def _yaml_rows(path, root_keys=None):
    """(dotted key, value text, comment) of every scalar or list in a YAML mapping file."""
    text = path.read_text(encoding='utf-8')
    lines = text.splitlines()

    def comment_at(line_no):
        line = lines[line_no]
        if '#' not in line:
            return ''
        column = line.index('#')
        parts = [line[column + 1:].strip()]
        for follow in lines[line_no + 1:]:      # a comment continued below, at the same column
            if follow.strip().startswith('#') and follow.index('#') == column:
                parts.append(follow[column + 1:].strip())
            else:
                break
        return ' '.join(parts)

    rows = []

    def walk(node, prefix):
        for key_node, value in node.value:
            key = f'{prefix}{key_node.value}'
            if isinstance(value, yaml.MappingNode):
                walk(value, key + '.')
            elif isinstance(value, yaml.SequenceNode):
                items = [v.value for v in value.value]
                shown = (f'[{items[0]} .. {items[-1]}] ({len(items)} values)' if len(items) > 4
                         else '[' + ', '.join(items) + ']')
                rows.append((key, shown, comment_at(key_node.start_mark.line)))
            else:
                rows.append((key, value.value, comment_at(key_node.start_mark.line)))

    root = yaml.compose(text)
    for key_node, value in root.value:
        if root_keys is None or key_node.value in root_keys:
            walk(value, f'{key_node.value}.')
    return rows


def graph_config_table(_modules):
    """The node sections of config/graph.yaml."""
    lines = ['| node section | parameter | value | comment |', '|---|---|---|---|']
    for key, value, comment in _yaml_rows(ROOT / 'config' / 'graph.yaml'):
        section, _, name = key.partition('.ros__parameters.')
        lines.append(f'| {section} | `{name}` | `{_cell(value)}` | {_cell(comment) or "-"} |')
    return '\n'.join(lines) + '\n'


def model_parameter_table(_modules):
    """The model parameters (`/**` of config/thermal_mgmt.yaml) with their bounds (validation)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from thermal_mgmt.model import validation  # pure Python: the bounds as the nodes declare them
    lines = ['| parameter | value | bounds | source, why (the file\'s comment) |',
             '|---|---|---|---|']
    for key, value, comment in _yaml_rows(ROOT / 'config' / 'thermal_mgmt.yaml', {'/**'}):
        name = key.removeprefix('/**.ros__parameters.')
        low_high = validation.bounds(name)
        shown = validation.describe_bounds(low_high) if low_high else '-'
        lines.append(f'| `{name}` | `{_cell(value)}` | {_cell(shown)} | '
                     f'{_cell(comment) or "-"} |')
    return '\n'.join(lines) + '\n'


# ----------------------------------------------------------------------------- layering
def _part(module_name):
    """The part of the package a module belongs to: its subpackage or top-level module."""
    parts = module_name.split('.')
    return parts[1] if len(parts) > 1 else None


def layering_graph(modules):
    """A Mermaid graph of which part of the package imports which (function-local included)."""
    edges = set()
    for module in modules.values():
        source = _part(module.name)
        for node in ast.walk(module.tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
            for target in targets:
                if target in modules or target.startswith('thermal_mgmt.'):
                    part = _part(target)
                    if part and source and part != source and (
                            target in modules or f'thermal_mgmt.{part}' in modules):
                        edges.add((source, part))
    lines = ['```mermaid', 'graph LR']
    lines += [f'    {a} --> {b}' for a, b in sorted(edges)]
    lines.append('```')
    return '\n'.join(lines) + '\n'


def command_help(command):
    """The `--help` text of a subcommand (words joined by '-': `bag-info`), 99 columns."""
    import contextlib
    import io
    import os
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from thermal_mgmt.cli import build_parser
    out, columns = io.StringIO(), os.environ.get('COLUMNS')
    os.environ['COLUMNS'] = '99'           # argparse wraps to the terminal's width
    try:
        with contextlib.redirect_stdout(out):
            build_parser().parse_args(command.split('-') + ['--help'])
    except SystemExit:
        pass
    finally:
        if columns is None:
            del os.environ['COLUMNS']
        else:
            os.environ['COLUMNS'] = columns
    return '```text\n' + out.getvalue().rstrip() + '\n```\n'


def _subcommands(parser, prefix=()):
    """(words, one-line help, takes --json) of every leaf subcommand, in the parser's order."""
    import argparse as _argparse
    rows = []
    for action in parser._actions:
        if isinstance(action, _argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                inner = _subcommands(sub, prefix + (name,))
                takes_json = any('--json' in a.option_strings for a in sub._actions)
                rows += inner or [(prefix + (name,), helps.get(name, ''), takes_json)]
    return rows


def commands_table(_modules):
    """Every subcommand of `thermal-mgmt` (the CLI's parser, imported)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from thermal_mgmt.cli import build_parser
    lines = ['| command | does | `--json` |', '|---|---|---|']
    for words, text, takes_json in _subcommands(build_parser()):
        lines.append(f'| `thermal-mgmt {" ".join(words)}` | {_cell(text or "")} | '
                     f'{"yes" if takes_json else "-"} |')
    return '\n'.join(lines) + '\n'


def metric_keys_table(modules):
    """The metrics schema and the timing keys, from their modules' constants (ast)."""
    metrics = modules['thermal_mgmt.model.metrics'].constants
    timing = modules['thermal_mgmt.analysis'].constants
    rows = [(key, 'every run (simulate, sweep and Monte Carlo rows, analyze, run)')
            for key in ast.literal_eval(metrics['METRIC_KEYS'])]
    rows.append((ast.literal_eval(metrics['BOILING_KEY']),
                 'where the water temperature is known (simulate, sweep)'))
    rows += [(key, 'analyze and run of a real-time (rate 1) bag')
             for key in ast.literal_eval(timing['TIMING_KEYS'])]
    lines = ['| key | reported by |', '|---|---|']
    lines += [f'| `{key}` | {where} |' for key, where in rows]
    return '\n'.join(lines) + '\n'


GENERATORS = {'topics': topics_table, 'node-parameters': parameter_table,
              'graph-config': graph_config_table, 'model-parameters': model_parameter_table,
              'layering': layering_graph, 'commands': commands_table,
              'metric-keys': metric_keys_table}


# ----------------------------------------------------------------------------- measurements
RESULTS = ROOT / 'bench' / 'results'
MEASURED_HEADER = ('<!-- generated by tools/gen_docs.py from bench/results/{area}.json: '
                   'do not edit -->')


def _figure(value):
    if isinstance(value, float):
        return f'{value:.4g}'
    return _cell(value)


def measured_page(area, records):
    """docs/measured_AREA.md: one section per benchmark run, its figures, how and where."""
    lines = [MEASURED_HEADER.format(area=area), f'# Measured: {area}', '',
             'Figures as the benchmarks printed them (`--json`), recorded with `--record` by '
             '`bench/_common.py`: each run with its command, machine, date and commit. Compare '
             'figures only within one run (ratios): the machine is shared.', '']
    for record in records:
        machine = record['machine']
        lines += [f'## {record["bench"]}', '',
                  f'    {record["command"]}', '',
                  f'{machine["cpus"]} CPUs ({_cell(machine["cpu"])}), {machine["system"]}; '
                  f'{record["date"]}; commit {record["commit"]}.', '',
                  '| figure | value |', '|---|---|']
        lines += [f'| {_cell(key)} | {_figure(value)} |'
                  for key, value in record['figures'].items()]
        lines.append('')
    return '\n'.join(lines)


def measured_pages():
    """{docs path: text} of every measurement page."""
    import json
    pages = {}
    for path in sorted(RESULTS.glob('*.json')):
        records = json.loads(path.read_text(encoding='utf-8'))
        pages[DOCS / f'measured_{path.stem}.md'] = measured_page(path.stem, records)
    return pages


# ----------------------------------------------------------------------------- rewriting
def render(text, modules):
    """`text` with every generated block rewritten; ValueError on an unknown block name."""
    def replace(match):
        name = match.group('name')
        if name.startswith('help-'):
            return match.group(1) + command_help(name[len('help-'):]) + match.group(4)
        if name not in GENERATORS:
            raise ValueError(f'unknown generated block "{name}" '
                             f'(known: {", ".join(GENERATORS)}, help-COMMAND)')
        return match.group(1) + GENERATORS[name](modules) + match.group(4)
    return _BLOCK.sub(replace, text)


def stale_pages(write=False):
    """Pages of docs/ whose generated blocks differ from the code (rewritten if `write`)."""
    modules = read_package()
    stale = []
    measured = measured_pages()
    for page in sorted(set(DOCS.glob('*.md')) | set(measured)):
        text = page.read_text(encoding='utf-8') if page.exists() else ''
        new = measured[page] if page in measured else render(text, modules)
        if new != text:
            stale.append(page)
            if write:
                page.write_text(new, encoding='utf-8')
    return stale


def main(argv=None):
    """Rewrite the generated blocks of docs/ (or, with --check, list the stale pages)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='only report stale pages (exit 1 if any)')
    args = parser.parse_args(argv)
    stale = stale_pages(write=not args.check)
    for page in stale:
        verb = 'stale' if args.check else 'rewrote'
        print(f'{verb}: {page.relative_to(ROOT)}', file=sys.stderr if args.check else sys.stdout)
    if args.check and stale:
        print('run `python tools/gen_docs.py` to regenerate', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
