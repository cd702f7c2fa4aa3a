"""config/foxglove_layout.json: every topic and field path it names exists in a recorded bag."""
import json
import re

import pytest

from conftest import REPO
from thermal_mgmt.bag import open_bag
from thermal_mgmt.model.params import load_config

pytestmark = [pytest.mark.ros, pytest.mark.slow]

LAYOUT = REPO / 'config' / 'foxglove_layout.json'
SAMPLE = REPO / 'bags' / 'sample_lap'
SCRIPT_TOPICS = '/studio_script/'


@pytest.fixture(scope='module')
def layout():
    return json.loads(LAYOUT.read_text())


@pytest.fixture(scope='module')
def first_messages():
    """{topic: first decoded message} of the sample bag (a lock-step run of the graph)."""
    out = {}
    with open_bag(SAMPLE) as bag:
        for m, msg in bag.decoded(log_time_order=False):
            out.setdefault(m.topic, msg)
    return out


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def _message_paths(layout):
    for panel, config in layout['configById'].items():
        for p in config.get('paths', []):
            yield panel, p['value']
        for key in ('topicToRender', 'topicPath'):
            if key in config:
                yield panel, config[key]


def _scripts(layout):
    """(name, inputs, output, source) of the layout's user scripts."""
    for node in layout['userNodes'].values():
        source = node['sourceCode']
        inputs = re.findall(r'"([^"]+)"', re.search(r'inputs = \[([^\]]*)\]', source).group(1))
        output = re.search(r'output = "([^"]+)"', source).group(1)
        yield node['name'], inputs, output, source


def _resolve(path, messages):
    """The value at `path` (topic, then fields) in the first message of its topic."""
    topic = max((t for t in messages if path == t or path.startswith(t + '.')), key=len,
                default=None)
    assert topic is not None, f'{path}: no such topic in the bag'
    value = messages[topic]
    for field in filter(None, path[len(topic):].split('.')):
        assert hasattr(value, field), f'{path}: {type(value).__name__} has no field {field}'
        value = getattr(value, field)
    return value


def test_every_panel_is_placed(layout):
    assert sorted(_leaves(layout['layout'])) == sorted(layout['configById'])


def test_every_path_exists_in_a_recorded_bag(layout, first_messages):
    outputs = {output: source for _, _, output, source in _scripts(layout)}
    checked = 0
    for panel, path in _message_paths(layout):
        if path.startswith(SCRIPT_TOPICS):
            topic, _, field = path.partition('.')
            assert topic in outputs, f'{panel}: {topic} is no script output'
            assert re.search(rf'\b{field}: number', outputs[topic]), f'{panel}: {path}'
            continue
        value = _resolve(path, first_messages)
        if panel.startswith('Plot!'):
            assert isinstance(value, float), f'{panel}: {path} is not a number'
        checked += 1
    assert checked >= 9


def test_hydraulic_power_script_reads_the_run_facts(layout, first_messages):
    (name, inputs, output, source), = _scripts(layout)
    for topic in inputs:
        assert topic in first_messages, f'script {name}: input {topic} not in the bag'
    assert isinstance(first_messages['/pump/flow'].data, float)
    facts = json.loads(first_messages['/graph/start'].data)['hydraulics']
    defaults = {key: float(value) for key, value in
                re.findall(r'(\w+): ([0-9.]+),', source.split('let hydraulics')[1])}
    assert set(defaults) == set(facts)       # the keys the run facts carry
    shipped = load_config(REPO / 'config' / 'thermal_mgmt.yaml').hydraulics
    assert defaults == {key: getattr(shipped, key) for key in defaults}
