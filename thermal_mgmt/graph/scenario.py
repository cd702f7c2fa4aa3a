"""A HIL scenario as a graph run: its options, its faults in the nodes' parameters, its record.

    opts = run_options(scenario, bag_dir, domain_id, workdir)   # RunOptions of the launcher
    record, plot = run_record(bag_dir, scenario)                # the bag as a hil RunRecord

`thermal-mgmt test` runs each scenario in a worker process of its own,
`python -m thermal_mgmt.graph.scenario SPEC.json` (SPEC: scenario, bag, domain id, result file),
which runs the graph with `launcher.run_graph` and writes the run's result as JSON; the command
evaluates the expectations from the bag.

Where the faults go (node parameter `hil_faults`, see nodes/fault_host.py): sensor faults and
the sensor model into engine_plant, pump faults into pump_actuator, controller faults into the
node of the controller under test, topic faults into every node (each wraps its own publishers
of the topic). An external controller under test (real time) is a node of its own: the run waits
for its publisher and makes it the active candidate from the start (`RunOptions.external`).
Every node runs in the launcher's process, in both time modes, except a controller that a fault
kills: it runs in a process of its own, so that only the controller dies.
"""
import json
import math
import sys
from pathlib import Path

import yaml

from thermal_mgmt import topics
from thermal_mgmt.control import strategies as cands
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.files import default_graph_config, read_yaml
from thermal_mgmt.graph.names import LAUNCHER_NODE, known_nodes
from thermal_mgmt.graph.options import RunOptions
from thermal_mgmt.graph.plan import SINGLE
from thermal_mgmt.hil.schema import load_scenario


def controller_node(scenario):
    """The node name of the controller under test."""
    return cands.BY_NAME[scenario.controller].node


def _graph_config(scenario, path):
    """config/graph.yaml with the scenario's faults and sensor in the node sections."""
    tree = read_yaml(default_graph_config(), 'graph config')
    topic_faults = [f.to_dict() for f in scenario.faults_of('topic')]
    own = {topics.ENGINE_PLANT_NODE: scenario.faults_of('sensor'),
           topics.PUMP_NODE: scenario.faults_of('pump'),
           controller_node(scenario): scenario.faults_of('controller')}
    for node in known_nodes():
        if node == LAUNCHER_NODE:
            continue
        faults = [f.to_dict() for f in own.get(node, [])] + topic_faults
        section = tree.setdefault(node, {}).setdefault('ros__parameters', {})
        if faults:
            section['hil_faults'] = json.dumps(faults)
        if node == topics.ENGINE_PLANT_NODE:
            section['sensor'] = dict(scenario.sensor)
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(tree, f, sort_keys=False)
    return str(path)


def _layout(scenario, path):
    """The controller under test alone in a process if a fault kills it, the rest together.

    Without a kill: lock-step None (the default, every node in the launcher), real time
    `single` too: one process starts in a few seconds where seven take tens on a loaded
    machine, and 100 Hz leaves one process idle most of each period.
    """
    if not any(f.kind == 'controller_kill' for f in scenario.faults):
        return None if scenario.lockstep else SINGLE
    victim = controller_node(scenario)
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump([[n for n in known_nodes() if n != victim], [victim]], f)
    return str(path)


def run_options(scenario, bag_dir, domain_id, workdir, progress=None):
    """The launcher's RunOptions of a scenario (its graph config and layout go into workdir)."""
    workdir = Path(workdir)
    layout = _layout(scenario, workdir / 'layout.yaml')
    # Lock-step in one process needs no discovery: with it off, no other graph on this machine
    # (another session on the same domain) can reach the run, nor the run it.
    alone = scenario.lockstep and layout is None   # (an external controller: real time)
    return RunOptions(
        controller=scenario.controller, external=scenario.external or None,
        # the controller under test and (added by the plan) the fallback: no idle candidates
        candidates=[scenario.controller], target_k=scenario.target_k,
        target_coasting_k=scenario.target_coasting_k, lap_file=scenario.lap,
        replay_bag=scenario.lap_bag, laps=scenario.laps, lockstep=scenario.lockstep,
        rate=None if scenario.lockstep else 1.0, switches=scenario.switches or None,
        bag_dir=str(bag_dir), graph_config=_graph_config(scenario, workdir / 'graph.yaml'),
        processes=layout, domain_id=domain_id, discovery='off' if alone else 'localhost',
        plant=scenario.plant, progress=progress, quiet=True)


def run_problem(scenario, result):
    """What went wrong in a run's result dict ('' if nothing): the injected kill is expected."""
    if result is None:
        return 'the run ended without a result (killed?)'
    if result.get('error'):
        return result['error']
    if result.get('interrupted'):
        return 'the run was interrupted'
    victim = controller_node(scenario) \
        if any(f.kind == 'controller_kill' for f in scenario.faults) else None
    problems = [c for c in result.get('crashed', ()) if c.get('node') != victim]
    if not problems:
        return ''
    c = problems[0]
    if c.get('stalled_at_step') is not None:
        return f'the graph stalled at step {c["stalled_at_step"]}'
    if c.get('messages_lost'):
        return f'the recorder lost messages: {json.dumps(c["messages_lost"])}'
    return f'node {c.get("node")} failed: {c.get("error") or c.get("exit_code")}'


def check_run(scenario):
    """Checks against the graph: controller, switches, topics, lap, windows, references.

    Returns the run's simulated duration, s.
    """
    from thermal_mgmt import paths
    from thermal_mgmt.hil.schema import check_against_run
    from thermal_mgmt.model import lap as lapmod
    from thermal_mgmt.model.params import load_config
    where = scenario.path
    if scenario.external:
        from thermal_mgmt.graph.options import check_external
        try:
            check_external(scenario.external, scenario.lockstep)
        except UserError as exc:
            raise UserError(f'{where}: controller: {exc}') from None
    if scenario.controller not in cands.CANDIDATES:
        raise UserError(f'{where}: controller "{scenario.controller}" (allowed: '
                        f'{", ".join(cands.CANDIDATES)})')
    for item in scenario.switches:
        if item.partition(':')[2] not in cands.CANDIDATES:
            raise UserError(f'{where}: switch to "{item.partition(":")[2]}" (allowed: '
                            f'{", ".join(cands.CANDIDATES)})')
    graph_topics = _graph_topics()
    for f in scenario.faults_of('topic'):
        name = f.params['topic']
        if name not in graph_topics and not name.startswith(
                (topics.HEAD_POSITIONS + '/', topics.HEAT_FLOW + '/')):
            raise UserError(f'{where}: faults[{f.index}] ({f.kind}): topic {name} is not a topic '
                            f'of the graph (e.g. {topics.PUMP_FLOW}, {topics.WATER_TEMPERATURE})')
    config = load_config(paths.default_config_path())
    dt = config.control.period_s
    if scenario.lap_bag:
        from thermal_mgmt import analysis
        lap, _ = analysis.lap_from_bag(scenario.lap_bag, dt)
    else:
        lap = lapmod.load_lap(scenario.lap or paths.default_lap_path())
    duration = lapmod.steps_per_lap(lap, dt) * scenario.laps * dt
    check_against_run(scenario, duration, dt)
    for e in scenario.expectations:
        ref = e.params.get('reference_bag')
        if ref and not (Path(ref).exists() or (Path(where).parent / ref).exists()):
            raise UserError(f'{where}: expectations[{e.index}]: reference_bag {ref}: no such bag')
    return duration


def _graph_topics():
    """The topic names the graph's nodes publish (topics.py and the candidates' topics)."""
    names = {v for v in vars(topics).values() if isinstance(v, str) and v.startswith('/')}
    for c in cands.CANDIDATES:
        names |= {topics.candidate_command_topic(c), f'/controller/{c}/target_temperature'}
    return names


def _fault_steps(bag_dir, scenario, dt_s):
    """{fault index: first step} as the bag's fault events say (else as planned)."""
    from thermal_mgmt.bag import open_bag
    from thermal_mgmt.hil.faults import window_steps
    steps = {f.index: window_steps(f.to_dict(), dt_s)[0] for f in scenario.faults}
    with open_bag(bag_dir) as bag:
        if topics.HIL_FAULT_EVENTS in {t.name for t in bag.topics()}:
            for _, msg in bag.decoded([topics.HIL_FAULT_EVENTS]):
                event = json.loads(msg.data)
                if event.get('event') == 'start':
                    steps[event['fault']] = event['step']
        lost = dict(bag.messages_lost)
    return steps, lost


def run_record(bag_dir, scenario=None):
    """(hil RunRecord, plot data) of a run bag; scenario: its faults' steps and windows."""
    import numpy as np

    from thermal_mgmt import analysis
    from thermal_mgmt.hil.expectations import RunRecord
    from thermal_mgmt.model.params import load_config
    series = analysis.read_run(bag_dir)
    info = series.info
    dt = float(info.get('dt_s') or 0.01)
    n = series.temperature_k.size
    if info.get('lockstep'):
        command = np.array([v for _, v in series.command[:n]])
    else:   # the last command logged before T_{k+1}, as the flow
        t_cmd = np.array([t for t, _ in series.command])
        v_cmd = np.array([v for _, v in series.command])
        limits = np.append(series.log_s[1:], np.inf)
        index = np.searchsorted(t_cmd, limits, side='right') - 1
        command = v_cmd[np.maximum(index, 0)] if v_cmd.size else np.full(n, np.nan)
    steps, lost = _fault_steps(bag_dir, scenario, dt) if scenario else ({}, {})
    config = load_config(info['config']) if info.get('config') else None
    record = RunRecord(
        dt_s=dt, temperature_k=series.temperature_k, flow_kg_s=series.flow_kg_s,
        command_kg_s=command, sensor_k=series.sensor_k,
        water_temperature_k=series.water_temperature_k, heat_flow_w=series.heat_flow_w,
        positions_k=series.positions_k,
        switches=[{'step': s.get('step'), 'active': s.get('active'), 'reason': s.get('reason')}
                  for s in series.switches if isinstance(s.get('step'), int)],
        messages_lost={t: c for t, c in lost.items() if t != topics.GRAPH_READY},
        steps_per_lap=info.get('steps_per_lap'),
        coolant_pressure_pa=config.engine.coolant_pressure_pa if config else None,
        fault_steps=steps)
    end_s = n * dt
    plot = {'time_s': record.time_s, 'temperature_k': record.temperature_k,
            'sensor_k': record.sensor_k, 'flow_kg_s': record.flow_kg_s,
            'target_k': info.get('target_k'),
            'switches': [(s['step'] * dt, s['active'], s['reason']) for s in record.switches],
            'faults': [(f.start_s, min(f.end_s, end_s) if not math.isinf(f.end_s) else end_s,
                        f.name) for f in (scenario.faults if scenario else ())]}
    return record, plot


def worker(spec_path):
    """Run one scenario's graph (the worker process); the result JSON goes to spec['result']."""
    from thermal_mgmt.graph.launcher import run_graph
    with open(spec_path, encoding='utf-8') as f:
        spec = json.load(f)
    out = {}
    try:
        scenario = load_scenario(spec['scenario'])
        opts = run_options(scenario, spec['bag'], spec['domain_id'], spec['workdir'],
                           lambda text: print(f'{scenario.name}: {text}', file=sys.stderr,
                                              flush=True))
        result = run_graph(opts)
        out = {'ok': result.ok, 'crashed': result.crashed, 'interrupted': result.interrupted,
               'bag': result.bag, 'wall_s': result.wall_s, 'run_s': result.run_s,
               'metrics': result.metrics, 'logs': result.logs}
    except UserError as exc:
        out = {'ok': False, 'error': str(exc)}
    with open(spec['result'], 'w', encoding='utf-8') as f:
        json.dump(out, f)
    return 0 if out.get('ok') else 1


if __name__ == '__main__':
    sys.exit(worker(sys.argv[1]))
