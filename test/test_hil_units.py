"""The pure HIL parts against hand-computed cases: sensor model, injectors, evaluators, schema."""
import math

import numpy as np
import pytest

from thermal_mgmt.errors import UserError
from thermal_mgmt.hil import faults as hf
from thermal_mgmt.hil.expectations import RunRecord, evaluate
from thermal_mgmt.hil.schema import parse_scenario
from thermal_mgmt.model import physics
from thermal_mgmt.model.sensor import Thermocouple

DT = 0.01


def fault(kind, start_s=0.0, end_s=None, index=0, **params):
    return {'index': index, 'kind': kind, 'name': kind, 'start_s': start_s, 'end_s': end_s,
            **params}


# -- sensor model ---------------------------------------------------------------------------
def test_thermocouple_lag_is_the_exact_first_order_step_response():
    tau = 0.1
    sensor = Thermocouple(time_constant_s=tau)
    sensor.reset(400.0)
    readings = [sensor.measure(410.0, DT) for _ in range(50)]
    k = np.arange(1, 51)
    analytic = 410.0 - 10.0 * np.exp(-k * DT / tau)   # y(t) = T + (y0 - T) e^(-t/tau)
    np.testing.assert_allclose(readings, analytic, rtol=0, atol=1e-12)


def test_thermocouple_ideal_by_default_and_noise_from_the_seed():
    ideal = Thermocouple()
    assert ideal.ideal and ideal.measure(401.234, DT) == 401.234
    a, b = Thermocouple(noise_sigma_k=0.5, seed=7), Thermocouple(noise_sigma_k=0.5, seed=7)
    ra = [a.measure(400.0, DT) for _ in range(4000)]
    assert ra == [b.measure(400.0, DT) for _ in range(4000)]
    # the generator's own draws, scaled: the noise is exactly sigma x N(0, 1) of that seed
    np.testing.assert_allclose(np.array(ra) - 400.0,
                               0.5 * np.random.default_rng(7).standard_normal(4000), atol=1e-9)
    q = Thermocouple(quantisation_k=0.25)
    assert q.measure(400.13, DT) == 400.25 and q.measure(400.12, DT) == 400.0


def test_thermocouple_rejects_negative_parameters():
    with pytest.raises(UserError, match='time_constant_s'):
        Thermocouple(time_constant_s=-1)


# -- injectors ------------------------------------------------------------------------------
def test_window_steps_follow_the_switch_rule():
    assert hf.window_steps(fault('sensor_stuck', 0.105, 0.2), DT) == (11, 20)
    assert hf.window_steps(fault('sensor_stuck', 0.1), DT) == (10, None)


def test_sensor_faults_by_hand():
    stuck = hf.SensorFaults([fault('sensor_stuck', 0.02, 0.04)], DT)
    assert [stuck.read(k, 400.0 + k) for k in range(6)] == [400, 401, 402, 402, 404, 405]
    drift = hf.SensorFaults([fault('sensor_drift', 0.01, rate_k_s=2.0)], DT)
    assert [drift.read(k, 400.0) for k in range(4)] == pytest.approx([400, 400, 400.02, 400.04])
    drop = hf.SensorFaults([fault('sensor_dropout', 0.01, 0.03)], DT)
    assert [drop.read(k, 1.0) for k in range(4)] == [1.0, None, None, 1.0]
    delay = hf.SensorFaults([fault('sensor_delay', 0.03, delay_s=0.02)], DT)
    assert [delay.read(k, float(k)) for k in range(6)] == [0, 1, 2, 1, 2, 3]
    chain = hf.SensorFaults([fault('sensor_offset', 0.0, offset_k=0.3, index=0),
                             fault('sensor_quantisation', 0.0, step_k=1.0, index=1)], DT)
    assert chain.read(0, 400.4) == 401.0          # offset first, then rounded
    noise = hf.SensorFaults([fault('sensor_noise', 0.0, sigma_k=2.0, seed=3)], DT)
    draws = 2.0 * np.random.default_rng(3).standard_normal(3)
    assert [noise.read(k, 0.0) for k in range(3)] == pytest.approx(draws, abs=1e-12)
    assert [e['event'] for k in range(5) for e in stuck.events(k)] == ['start', 'end']


def test_pump_faults_by_hand():
    tau, lo, hi = 0.1, 0.1, 2.0
    ref = physics.pump_step(1.0, 2.0, DT, tau, lo, hi)
    capped = hf.PumpFaults([fault('pump_max_flow', 0.0, max_flow_kg_s=1.2)], DT)
    assert capped.step(0, 1.0, 2.0, DT, tau, lo, hi) == physics.pump_step(1.0, 1.2, DT, tau, lo,
                                                                          1.2)
    failed = hf.PumpFaults([fault('pump_failure', 0.0)], DT)
    assert failed.step(0, 1.0, 2.0, DT, tau, lo, hi) == pytest.approx(math.exp(-DT / tau))
    stuck = hf.PumpFaults([fault('pump_stuck', 0.01, flow_kg_s=-1.0)], DT)
    assert stuck.step(0, 1.0, 2.0, DT, tau, lo, hi) == ref
    assert stuck.step(1, 0.7, 2.0, DT, tau, lo, hi) == 0.7
    assert stuck.step(2, 0.7, 0.1, DT, tau, lo, hi) == 0.7
    dead = hf.PumpFaults([fault('pump_dead_time', 0.0, delay_s=0.02)], DT)
    commands = [0.5, 0.6, 0.7, 0.8]
    applied = [dead.step(k, 1.0, u, DT, tau, lo, hi) for k, u in enumerate(commands)]
    expect = [physics.pump_step(1.0, u, DT, tau, lo, hi) for u in (0.5, 0.5, 0.5, 0.6)]
    assert applied == expect


def test_controller_and_topic_faults_by_hand():
    c = hf.ControllerFaults([fault('controller_nan', 0.01, 0.02, index=0),
                             fault('controller_out_of_range', 0.03, 0.04, command_kg_s=9.0,
                                   index=1),
                             fault('controller_silent', 0.05, 0.06, index=2),
                             fault('controller_kill', 0.07, index=3)], DT)
    actions = [c.action(k) for k in range(8)]
    assert actions[0] == hf.PASS and math.isnan(actions[1]) and actions[3] == 9.0
    assert actions[5] == hf.SILENT and actions[7] == hf.KILL and actions[6] == hf.PASS
    t = hf.TopicFaults([fault('topic_delay', 0.02, 0.04, topic='/x', delay_s=0.01)], DT,
                       copy=lambda m: list(m))
    msg, sent = [0], []
    for n in range(5):
        msg[0] = n                      # the publisher reuses its message object
        sent.append(t.publish(n, msg)[0])
    assert sent == [0, 1, 1, 2, 4]
    lost = hf.TopicFaults([fault('topic_lost', 0.01, 0.02, topic='/x')], DT, copy=list)
    assert [lost.publish(n, [n]) for n in range(3)] == [[0], None, [2]]


def test_injectors_group_a_nodes_faults_by_host():
    import json
    text = json.dumps([fault('sensor_stuck', 1.0), fault('topic_lost', 0.0, topic='/a'),
                       fault('pump_failure', 2.0)])
    out = hf.injectors(text, DT, copy=list)
    assert set(out) == {'sensor', 'pump', 'topics'} and set(out['topics']) == {'/a'}


# -- evaluators -----------------------------------------------------------------------------
def _exp(kind, limit, **params):
    from thermal_mgmt.hil.schema import EXPECTATION_KINDS, Expectation
    key, unit, sense, spec = EXPECTATION_KINDS[kind]
    full = {name: default for name, (_, default) in spec.items()}
    full.update(params)
    return Expectation(0, kind, kind, limit, unit, sense, full)


def test_evaluators_by_hand():
    t = np.array([400.0, 405.0, 411.0, 412.0, 409.0, 400.0])
    u = np.array([1.0, 1.0, 1.1, 1.5, 1.5, 1.4])
    rec = RunRecord(dt_s=0.5, temperature_k=t, flow_kg_s=u, command_kg_s=u,
                    water_temperature_k=np.array([350.0, 360.0, 355.0]),
                    heat_flow_w=np.full(6, 2000.0), steps_per_lap=3,
                    coolant_pressure_pa=101325.0,
                    switches=[{'step': 3, 'active': 'mechanical', 'reason': 'watchdog: x'}],
                    fault_steps={0: 1}, messages_lost={'/a': 2})
    v = evaluate(_exp('max_temperature', 412.0), rec)
    assert v.measured == 412.0 and v.passed
    assert evaluate(_exp('max_temperature', 411.0, end_s=1.5), rec).measured == 411.0
    assert evaluate(_exp('time_above', 0.9, temperature_k=410.0), rec).measured == 1.0
    assert not evaluate(_exp('time_above', 0.9, temperature_k=410.0), rec).passed
    assert evaluate(_exp('std_temperature', 9, start_s=1.0, end_s=2.0), rec).measured == 0.5
    assert evaluate(_exp('fallback_within', 2, fault=0), rec).measured == 2.0
    assert evaluate(_exp('switch_flow_step', 0.5), rec).measured == pytest.approx(0.4)
    ref = RunRecord(dt_s=0.5, temperature_k=t, flow_kg_s=u, heat_flow_w=np.full(6, 3000.0),
                    steps_per_lap=3)
    assert evaluate(_exp('heat_saving', 1.0), rec, ref).measured == pytest.approx(1.0)
    lost = evaluate(_exp('no_message_lost', 0), rec)
    assert lost.measured == 2 and not lost.passed
    # water at 1 atm boils at 373.12 K (IAPWS-IF97); the largest water temperature is 360 K
    assert evaluate(_exp('boiling_margin', 10.0), rec).measured == pytest.approx(13.12, abs=0.01)
    no_fault = RunRecord(dt_s=0.5, temperature_k=t, flow_kg_s=u)
    v = evaluate(_exp('fallback_within', 2, fault=0), no_fault)
    assert v.measured == math.inf and not v.passed
    v = evaluate(_exp('max_temperature', 1, position='exhaust_bridge'), no_fault)
    assert v.measured is None and 'not recorded' in v.message()


# -- schema ---------------------------------------------------------------------------------
BASE = {'controller': 'ff_pid', 'expectations': [{'kind': 'max_temperature', 'max_k': 415}]}


@pytest.mark.parametrize('change, needle', [
    ({'controller': None}, 'controller'),
    ({'expectations': []}, 'missing key "expectations"'),
    ({'bogus': 1}, 'unknown key "bogus"'),
    ({'time_mode': 'fast'}, 'time_mode "fast" (allowed: lockstep, realtime)'),
    ({'faults': [{'kind': 'sensor_melt'}]}, "faults[0]: kind 'sensor_melt' (allowed:"),
    ({'faults': [{'kind': 'sensor_offset'}]}, 'faults[0] (sensor_offset): missing key "offset_k"'),
    ({'faults': [{'kind': 'sensor_stuck', 'start_s': 5, 'end_s': 4}]}, 'must be > start_s 5'),
    ({'faults': [{'kind': 'controller_kill', 'end_s': 4}]}, 'acts once'),
    ({'faults': [{'kind': 'pump_max_flow', 'max_flow_kg_s': 'x'}]}, 'not a finite number'),
    ({'expectations': [{'kind': 'max_temperature'}]}, 'missing key "max_k" (the limit, K)'),
    ({'expectations': [{'kind': 'fallback_within', 'max_periods': 3}]}, 'fault 0: the index'),
    ({'expected_verdict': 'FAIL'}, 'needs a "reason"'),
    ({'time_mode': 'realtime', 'faults': [{'kind': 'sensor_dropout'}]}, 'lock-step only'),
    ({'lap': 'nope.csv'}, 'lap nope.csv: no such file'),
])
def test_schema_errors_are_one_line_naming_the_key(change, needle):
    data = dict(BASE)
    data.update(change)
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(UserError) as info:
        parse_scenario(data, 'scn.yaml')
    message = str(info.value)
    assert needle in message and '\n' not in message and message.startswith('scn.yaml')


def test_schema_defaults():
    s = parse_scenario(dict(BASE, faults=[{'kind': 'sensor_noise', 'sigma_k': 1.0}], seed=5),
                       'dir/x.yaml')
    assert s.name == 'x' and s.lockstep and s.laps == 1 and s.expected_verdict == 'PASS'
    assert s.faults[0].params['seed'] == 5 and math.isinf(s.faults[0].end_s)
    assert s.expectations[0].name == 'max_temperature <= 415 K'
    assert s.sensor == {'time_constant_s': 0.0, 'noise_sigma_k': 0.0, 'quantisation_k': 0.0,
                        'seed': 0}


def test_docs_page_names_every_key_kind_and_field_of_the_schema():
    from pathlib import Path

    from thermal_mgmt.hil.schema import EXPECTATION_KINDS, FAULT_KINDS, TOP_LEVEL
    from thermal_mgmt.model.sensor import SENSOR_PARAMETERS
    text = (Path(__file__).resolve().parents[1] / 'docs' / 'hil.md').read_text()
    names = set(TOP_LEVEL) | set(FAULT_KINDS) | set(EXPECTATION_KINDS)
    names |= {f for _, fields in FAULT_KINDS.values() for f in fields}
    names |= {limit for limit, *_ in EXPECTATION_KINDS.values()}
    names |= {f for *_, fields in EXPECTATION_KINDS.values() for f in fields}
    names |= {f'sensor.{p}' for p in SENSOR_PARAMETERS}
    missing = sorted(n for n in names if f'`{n}`' not in text)
    assert not missing, missing


def test_schema_external_controller_and_its_plan(tmp_path):
    """`controller: {external: NAME}`: the fallback's built-in beside it; the plan makes NAME
    active from the start and waits for its publisher as for hardware."""
    from thermal_mgmt.graph.options import RunOptions
    from thermal_mgmt.graph.plan import GraphPlan
    from thermal_mgmt.graph.scenario import run_options
    s = parse_scenario(dict(BASE, controller={'external': 'rig'}, time_mode='realtime'),
                       'x.yaml')
    assert s.external == 'rig' and s.controller == 'mechanical' and not s.lockstep
    assert parse_scenario(BASE, 'x.yaml').external == ''
    by_topic = dict(BASE, controller={'external': '/controller/rig/flow_command'},
                    time_mode='realtime')
    assert parse_scenario(by_topic, 'x.yaml').external == 'rig'
    with pytest.raises(UserError, match='give the name or the topic /controller/NAME/flow_co'):
        parse_scenario(dict(by_topic, controller={'external': '/rig/command'}), 'x.yaml')
    opts = run_options(s, tmp_path / 'bag', 7, tmp_path)
    assert opts.external == 'rig' and opts.processes == 'single' and opts.rate == 1.0
    plan = GraphPlan(opts)
    topic = '/controller/rig/flow_command'
    manager = plan.tree['controller_manager']['ros__parameters']
    assert manager['active'] == 'rig' and manager['candidates'] == ['mechanical', 'rig']
    # one publisher (the external node), manager and recorder subscribe; the launcher starts
    # every node but it, and writes no parameters for it
    assert plan.expected_endpoints()[topic] == (1, 2) and topic in plan.recorded_topics()
    assert 'external:rig' in plan.split.hardware and 'external:rig' not in plan.split.local
    assert 'external:rig' not in plan.tree and plan.info['controller'] == 'rig'
    for kwargs, needle in (({'lockstep': True, 'rate': None}, 'real time only'),
                           ({'rate': 10.0}, 'real time only'),
                           ({'external': 'ff_pid'}, 'not a built-in'),
                           ({'external': 'a/b'}, 'letters, digits and _')):
        with pytest.raises(UserError, match=needle):
            GraphPlan(RunOptions(**dict({'external': 'rig', 'record': False}, **kwargs)))
