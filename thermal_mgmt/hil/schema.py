"""The scenario file: one YAML mapping -> a validated `Scenario`, or one UserError line.

    scenario = load_scenario('config/scenarios/sensor_stuck.yaml')

Every key, kind, field, unit and default of the file is in the tables of this module
(`TOP_LEVEL`, `FAULT_KINDS`, `EXPECTATION_KINDS`); docs/hil.md shows them. Times are seconds
from the start of the run (step k is at k dt); a fault acts on the steps k with
start_s <= k dt < end_s (no end_s: to the end of the run).
"""
import math
from dataclasses import dataclass, field
from pathlib import Path

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.plant_kinds import BUILTIN_PLANTS as PLANTS
from thermal_mgmt.model.plant_kinds import LUMPED

TIME_MODES = ('lockstep', 'realtime')
VERDICTS = ('PASS', 'FAIL')

# top-level key -> (type, default, what it is)
TOP_LEVEL = {
    'name': ('str', None, 'the scenario\'s name in the output (default: the file name)'),
    'description': ('str', '', 'what the scenario tests, for the report'),
    'expected_verdict': ('str', 'PASS', 'PASS, or FAIL for a scenario meant to show a failure'),
    'reason': ('str', '', 'why the expected verdict is FAIL (required then)'),
    'lap': ('str', None, 'lap file (CSV), relative to the scenario file (default: the '
                         'default lap)'),
    'lap_bag': ('str', None, 'a run bag whose lap drives the plant instead of `lap`'),
    'laps': ('int', 1, 'laps to run'),
    'plant': ('str', LUMPED, f'engine plant: {" or ".join(PLANTS)}'),
    'controller': ('str|dict', None, 'the controller under test (required): a built-in name, '
                                     'or {external: NAME} (real time)'),
    'time_mode': ('str', 'lockstep', 'lockstep (default, reproducible) or realtime'),
    'target_k': ('number', None, 'target temperature, K (default: config)'),
    'target_coasting_k': ('number', None, 'coasting target, K (default: = target_k)'),
    'switches': ('list', [], 'lock-step switch schedule: [{time_s, to}, ...]'),
    'sensor': ('dict', {}, 'the sensor model: time_constant_s, noise_sigma_k, quantisation_k, '
                           'seed (all 0: ideal)'),
    'seed': ('int', 0, 'seed of the noise faults without their own'),
    'timeout_s': ('number', None, 'wall s after which the run counts as hung (default: '
                                  '60 + 3 x the simulated time)'),
    'faults': ('list', [], 'the faults (FAULT_KINDS)'),
    'expectations': ('list', None, 'the expectations (EXPECTATION_KINDS), at least one'),
}

# fault kind -> (host, {field: (type, default (None: required), unit and meaning)})
FAULT_KINDS = {
    'sensor_stuck': ('sensor', {}),
    'sensor_offset': ('sensor', {'offset_k': ('number', None, 'K added to the reading')}),
    'sensor_drift': ('sensor', {'rate_k_s': ('number', None, 'K/s added from the start')}),
    'sensor_noise': ('sensor', {'sigma_k': ('number', None, 'K, standard deviation'),
                                'seed': ('int', -1, 'generator seed (-1: the scenario seed)')}),
    'sensor_dropout': ('sensor', {}),
    'sensor_delay': ('sensor', {'delay_s': ('number', None, 's, a whole number of periods')}),
    'sensor_quantisation': ('sensor', {'step_k': ('number', None, 'K, the resolution')}),
    'pump_max_flow': ('pump', {'max_flow_kg_s': ('number', None, 'kg/s, the reduced maximum')}),
    'pump_stuck': ('pump', {'flow_kg_s': ('number', -1.0,
                                          'kg/s held (-1: the flow at the start)')}),
    'pump_dead_time': ('pump', {'delay_s': ('number', None, 's added between command and '
                                                            'pump, a whole number of periods')}),
    'pump_failure': ('pump', {}),
    'controller_kill': ('controller', {}),
    'controller_silent': ('controller', {}),
    'controller_nan': ('controller', {}),
    'controller_out_of_range': ('controller', {'command_kg_s': ('number', None,
                                                                'kg/s commanded instead')}),
    'topic_lost': ('topic', {'topic': ('str', None, 'the topic whose messages are lost')}),
    'topic_delay': ('topic', {'topic': ('str', None, 'the delayed topic'),
                              'delay_s': ('number', None, 's, a whole number of periods')}),
}
# every fault: start_s (default 0), end_s (default: the end of the run), name (default kind@t)
FAULT_COMMON = {'kind', 'name', 'start_s', 'end_s'}
# faults that act once: no end_s
ONE_SHOT = ('controller_kill',)

# kind -> (limit key, unit, 'max' (measured <= limit) | 'min' (>=), {field: (type, default)})
_WINDOW = {'start_s': ('number', 0.0), 'end_s': ('number', -1.0)}
EXPECTATION_KINDS = {
    'max_temperature': ('max_k', 'K', 'max', dict(_WINDOW, position=('str', ''))),
    'time_above': ('max_s', 's', 'max', dict(_WINDOW, position=('str', ''),
                                             temperature_k=('number', None))),
    'std_temperature': ('max_k', 'K', 'max', dict(_WINDOW, position=('str', ''))),
    'fallback_within': ('max_periods', 'periods', 'max', {'fault': ('int', 0)}),
    'switch_flow_step': ('max_kg_s', 'kg/s', 'max', {}),
    'heat_saving': ('min_kw', 'kW', 'min', {'reference_bag': ('str', None)}),
    'no_message_lost': ('max_messages', 'messages', 'max', {}),
    'boiling_margin': ('min_k', 'K', 'min', {}),
}
# the built-in that runs beside an external controller under test (the manager's fallback)
EXTERNAL_BESIDE = 'mechanical'
# limits with a default (the others are required)
LIMIT_DEFAULTS = {'no_message_lost': 0}


@dataclass
class Fault:
    """One fault of a scenario: where it acts (`host`), when, and its fields."""

    index: int
    kind: str
    host: str
    name: str
    start_s: float
    end_s: float          # math.inf: to the end of the run
    params: dict

    def to_dict(self):
        """The JSON the hosting node's `hil_faults` parameter carries."""
        return {'index': self.index, 'kind': self.kind, 'name': self.name,
                'start_s': self.start_s, 'end_s': None if math.isinf(self.end_s) else self.end_s,
                **self.params}


@dataclass
class Expectation:
    """One expectation: a measured quantity, its limit and unit, and how they compare."""

    index: int
    kind: str
    name: str
    limit: float
    unit: str
    sense: str            # 'max': measured <= limit passes; 'min': measured >= limit
    params: dict


@dataclass
class Scenario:
    """A validated scenario file."""

    path: str
    name: str
    description: str
    expected_verdict: str
    reason: str
    lap: str
    lap_bag: str
    laps: int
    plant: str
    controller: str
    lockstep: bool
    target_k: float
    target_coasting_k: float
    switches: list                      # 'TIME:NAME' strings (RunOptions.switches)
    sensor: dict
    seed: int
    timeout_s: float
    faults: list = field(default_factory=list)
    expectations: list = field(default_factory=list)
    external: str = ''                  # an external controller under test ('' : the built-in)

    def faults_of(self, host):
        """The faults a host (sensor, pump, controller, topic) injects."""
        return [f for f in self.faults if f.host == host]


def _check(value, kind, where):
    if kind == 'number':
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise UserError(f'{where}: {value!r} is not a finite number')
        return float(value)
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f'{where}: {value!r} is not an integer')
        return value
    if kind == 'str|dict':
        if not isinstance(value, (str, dict)):
            raise UserError(f'{where}: {value!r} is not a name or a mapping')
        return value
    types = {'str': str, 'list': list, 'dict': dict}
    if not isinstance(value, types[kind]):
        article = 'an' if kind == 'int' else 'a'
        raise UserError(f'{where}: {value!r} is not {article} {kind}')
    return value


def _fields(data, spec, where, common=(), none_is_default=False):
    """{field: checked value} of a mapping against {field: (type, default, ...)}.

    A default None means required (none_is_default: the value None when absent).
    """
    unknown = sorted(set(data) - set(spec) - set(common))
    if unknown:
        allowed = ', '.join(sorted(set(spec) | set(common)))
        raise UserError(f'{where}: unknown key "{unknown[0]}" (allowed: {allowed})')
    out = {}
    for name, (kind, default, *_) in spec.items():
        if name in data:
            out[name] = _check(data[name], kind, f'{where}: {name}')
        elif default is None and not none_is_default:
            raise UserError(f'{where}: missing key "{name}"')
        else:
            out[name] = default
    return out


def _kind(data, where, table):
    """(kind, where naming it) of a fault or expectation mapping."""
    if not isinstance(data, dict):
        raise UserError(f'{where}: must be a mapping with a "kind"')
    kind = data.get('kind')
    if kind not in table:
        raise UserError(f'{where}: kind {kind!r} (allowed: {", ".join(table)})')
    return kind, f'{where} ({kind})'


def _parse_fault(i, data, where, seed):
    kind, where = _kind(data, f'{where}: faults[{i}]', FAULT_KINDS)
    host, spec = FAULT_KINDS[kind]
    params = _fields(data, spec, where, FAULT_COMMON)
    start = _check(data.get('start_s', 0.0), 'number', f'{where}: start_s')
    if start < 0:
        raise UserError(f'{where}: start_s {start:g}: must be >= 0')
    end = data.get('end_s')
    if end is None:
        end = math.inf
    else:
        if kind in ONE_SHOT:
            raise UserError(f'{where}: end_s: a {kind} acts once, it has no end')
        end = _check(end, 'number', f'{where}: end_s')
        if not end > start:
            raise UserError(f'{where}: end_s {end:g}: must be > start_s {start:g}')
    for key in ('sigma_k', 'step_k', 'delay_s', 'max_flow_kg_s'):
        if key in params and not params[key] > 0:
            raise UserError(f'{where}: {key} {params[key]:g}: must be > 0')
    if params.get('seed') == -1:
        params['seed'] = seed
    if 'seed' in params and params['seed'] < 0:
        raise UserError(f'{where}: seed {params["seed"]}: must be >= 0 (or -1)')
    if kind == 'pump_stuck' and params['flow_kg_s'] < 0 and params['flow_kg_s'] != -1.0:
        raise UserError(f'{where}: flow_kg_s {params["flow_kg_s"]:g}: must be >= 0 (or -1)')
    if 'topic' in params and not params['topic'].startswith('/'):
        raise UserError(f'{where}: topic "{params["topic"]}": must be absolute (start with /)')
    name = _check(data.get('name', f'{kind}@{start:g}s'), 'str', f'{where}: name')
    return Fault(i, kind, host, name, start, end, params)


def _parse_expectation(i, data, where, faults):
    kind, where = _kind(data, f'{where}: expectations[{i}]', EXPECTATION_KINDS)
    limit_key, unit, sense, spec = EXPECTATION_KINDS[kind]
    params = _fields(data, spec, where, {'kind', 'name', limit_key})
    if limit_key in data:
        limit = _check(data[limit_key], 'number', f'{where}: {limit_key}')
    elif kind in LIMIT_DEFAULTS:
        limit = float(LIMIT_DEFAULTS[kind])
    else:
        raise UserError(f'{where}: missing key "{limit_key}" (the limit, {unit})')
    if 'end_s' in params and params['end_s'] != -1.0 and not params['end_s'] > params['start_s']:
        raise UserError(f'{where}: end_s {params["end_s"]:g}: must be > start_s')
    if kind == 'fallback_within' and not 0 <= params['fault'] < len(faults):
        raise UserError(f'{where}: fault {params["fault"]}: the index of one of the '
                        f'{len(faults)} fault(s) (from 0)')
    word = {'max': '<=', 'min': '>='}[sense]
    name = _check(data.get('name', f'{kind} {word} {limit:g} {unit}'), 'str', f'{where}: name')
    return Expectation(i, kind, name, limit, unit, sense, params)


def _external_name(value, where):
    """NAME of `external: NAME` or of `external: /controller/NAME/flow_command`."""
    from thermal_mgmt import topics
    if not value.startswith('/'):
        return value
    parts = value.split('/')
    if len(parts) == 4 and parts[2] and topics.candidate_command_topic(parts[2]) == value:
        return parts[2]
    raise UserError(f'{where}: controller external {value}: give the name or the topic '
                    f'{topics.candidate_command_topic("NAME")} it publishes on')


def parse_scenario(data, path='<scenario>'):
    """A Scenario from the file's mapping (UserError naming the file and key otherwise)."""
    where = str(path)
    if not isinstance(data, dict):
        raise UserError(f'{where}: a scenario must be a YAML mapping')
    top = _fields(data, TOP_LEVEL, where, none_is_default=True)
    if top['controller'] is None:
        raise UserError(f'{where}: missing key "controller" (the controller under test)')
    if top['expectations'] is None or not top['expectations']:
        raise UserError(f'{where}: missing key "expectations" (at least one)')
    for key, allowed in (('time_mode', TIME_MODES), ('plant', PLANTS),
                         ('expected_verdict', VERDICTS)):
        if top[key] not in allowed:
            raise UserError(f'{where}: {key} "{top[key]}" (allowed: {", ".join(allowed)})')
    if top['expected_verdict'] == 'FAIL' and not top['reason'].strip():
        raise UserError(f'{where}: expected_verdict FAIL needs a "reason" (why it fails)')
    if top['laps'] < 1:
        raise UserError(f'{where}: laps {top["laps"]}: at least 1')
    if top['lap'] and top['lap_bag']:
        raise UserError(f'{where}: lap and lap_bag exclude each other')
    base = Path(path).parent
    for key in ('lap', 'lap_bag'):
        if top[key]:
            p = Path(top[key])
            if not p.is_absolute() and (base / p).exists():
                p = base / p
            if not p.exists():
                raise UserError(f'{where}: {key} {top[key]}: no such file or directory')
            top[key] = str(p)
    lockstep = top['time_mode'] == 'lockstep'
    controller, external = top['controller'], ''
    if isinstance(controller, dict):
        # an external node under test; the fallback's built-in runs beside it
        external = _external_name(_fields(controller, {'external': ('str', None)},
                                          f'{where}: controller')['external'], where)
        if lockstep:
            raise UserError(f'{where}: controller external {external}: needs time_mode realtime '
                            '(lock-step cannot drive a node outside the launcher step by step)')
        controller = EXTERNAL_BESIDE
    switches = []
    for i, item in enumerate(top['switches']):
        w = f'{where}: switches[{i}]'
        item = _check(item, 'dict', w)
        s = _fields(item, {'time_s': ('number', None), 'to': ('str', None)}, w)
        switches.append(f'{s["time_s"]}:{s["to"]}')
    if switches and not lockstep:
        raise UserError(f'{where}: switches need time_mode lockstep')
    from thermal_mgmt.model.sensor import SENSOR_PARAMETERS
    sensor = _fields(top['sensor'], {k: ('int' if isinstance(d, int) else 'number', d)
                                     for k, (d, _) in SENSOR_PARAMETERS.items()},
                     f'{where}: sensor')
    faults = [_parse_fault(i, f, where, top['seed'])
              for i, f in enumerate(_check(top['faults'], 'list', f'{where}: faults'))]
    if not lockstep:
        for f in faults:
            if f.kind == 'sensor_dropout' or f.kind == 'topic_lost':
                raise UserError(f'{where}: faults[{f.index}] ({f.kind}): lock-step only (in '
                                'real time the lap player is paced by the messages it drops)')
    if external:
        for f in faults:
            if f.host == 'controller':
                raise UserError(f'{where}: faults[{f.index}] ({f.kind}): acts inside a built-in '
                                f'controller\'s node, not in the external {external} (stop or '
                                'silence the external node yourself)')
    expectations = [_parse_expectation(i, e, where, faults)
                    for i, e in enumerate(_check(top['expectations'], 'list',
                                                 f'{where}: expectations'))]
    if top['timeout_s'] is not None and not top['timeout_s'] > 0:
        raise UserError(f'{where}: timeout_s {top["timeout_s"]:g}: must be > 0')
    return Scenario(path=str(path), name=top['name'] or Path(path).stem,
                    description=top['description'], expected_verdict=top['expected_verdict'],
                    reason=top['reason'], lap=top['lap'], lap_bag=top['lap_bag'],
                    laps=top['laps'], plant=top['plant'], controller=controller,
                    lockstep=lockstep, target_k=top['target_k'],
                    target_coasting_k=top['target_coasting_k'], switches=switches,
                    sensor=sensor, seed=top['seed'], timeout_s=top['timeout_s'],
                    faults=faults, expectations=expectations, external=external)


def load_scenario(path):
    """Read and validate one scenario file."""
    from thermal_mgmt.model.params import read_params_file
    return parse_scenario(read_params_file(path), path)


def check_against_run(scenario, duration_s, dt_s):
    """Checks that need the run's length and period: windows inside it, whole-period delays."""
    where = scenario.path
    for f in scenario.faults:
        if f.start_s >= duration_s:
            raise UserError(f'{where}: faults[{f.index}] ({f.kind}): start_s {f.start_s:g} is '
                            f'not before the end of the run ({duration_s:g} s)')
        if 'delay_s' in f.params:
            steps = f.params['delay_s'] / dt_s
            if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
                raise UserError(f'{where}: faults[{f.index}] ({f.kind}): delay_s '
                                f'{f.params["delay_s"]:g} is not a whole number of '
                                f'{dt_s:g} s periods')
    for e in scenario.expectations:
        end = e.params.get('end_s', -1.0)
        if e.params.get('start_s', 0.0) >= duration_s or end > duration_s + 1e-9:
            raise UserError(f'{where}: expectations[{e.index}] ({e.kind}): its window is not '
                            f'inside the run (0..{duration_s:g} s)')
