"""A recorded graph run (bag) -> per-step series -> lap metrics, with the definitions of simulate.

Samples (one per control step, as the offline kernel records them): T_k from
`/engine/cylinder_head_temperature` (ordered by header stamp), the heat flow of step k from
`/engine/heat_flow` (the plant publishes one per step, in order), and the flow of step k, m_{k+1},
the pump's answer to u_k: in lock-step the k-th `/pump/flow` message; in timed modes the last
`/pump/flow` logged no later than T_{k+1} (the log clock is the graph's, quantised to the step in
sim time, so the flow is exact to a step; the temperature and heat flow are exact). A lap is
`steps_per_lap` steps; the scored lap is the last complete one unless one is named.

Timing of a real-time run (rate 1; `timing_metrics`), from the stamps the nodes write, not from
log times (the recorder runs at normal priority): the plant's T_k header stamps (its clock when
it published T_k, at each tick) and the pump's `/pump/flow_stamp` (its clock when it published
each answer; both nodes read the same system clock). Jitter is |s_{k+1} - s_k - dt|; a gap of n
periods between two ticks is n - 1 missed periods; a step whose pump answer (the first answer
stamped at or after s_k) is not in before s_{k+1} is missed too (the plant closed it with a stale
flow); sensor-to-actuator latency of step k is that answer's stamp minus s_k.

Where the sensor is not ideal (a sensor model or a HIL fault), T_k is the solid's
(`/engine/true/cylinder_head_temperature`) and `sensor_k` the reading the controllers saw (the
head topic, by stamp; NaN where no message went out).

A resolved plant's positions (`/engine/head/<position>`, ordered by header stamp like T_k) and
gas-side heat flow per region (`/engine/heat_flow/<region>`, one per step in order like the heat
flow) are read too, in the plant's order when the run info names it.

The run's facts (period, lap duration, laps, controller, hydraulics) come from the launcher's
`/graph/start` message (std_msgs/String JSON, recorded with the run); a bag without it needs them
given (`steps_per_lap`, `dt_s`, config).
"""
import json
from dataclasses import dataclass, field

import numpy as np

from thermal_mgmt import topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.lap import Lap
from thermal_mgmt.model.metrics import lap_metrics
from thermal_mgmt.model.params import HydraulicParams

START_TOPIC = topics.GRAPH_START
ACTIVE_TOPIC = topics.ACTIVE_CONTROLLER
NEEDED = (topics.HEAD_TEMPERATURE, topics.HEAT_FLOW, topics.PUMP_FLOW)
TRUE_TOPIC = topics.HEAD_TEMPERATURE_TRUE


@dataclass
class RunSeries:
    """Per-step series of a recorded run (all steps, not only the scored lap)."""

    info: dict
    temperature_k: np.ndarray
    heat_flow_w: np.ndarray
    flow_kg_s: np.ndarray
    stamps_s: np.ndarray
    speed_rpm: np.ndarray
    full_load: np.ndarray
    water_temperature_k: np.ndarray = None
    log_s: np.ndarray = None                          # log time of each T_k message
    stamps_ns: np.ndarray = None                      # header stamp of each T_k, ns (int)
    answer_stamps_ns: np.ndarray = None               # /pump/flow_stamp stamps, ns (int)
    positions_k: dict = field(default_factory=dict)   # {position: T_k array} (resolved plants)
    region_heat_flow_w: dict = field(default_factory=dict)  # {region: W array, gas side}
    sensor_k: np.ndarray = None                       # the reading of T_k (NaN: none), if not T_k
    command: list = field(default_factory=list)       # (log_time_s, value) forwarded commands
    active: list = field(default_factory=list)        # (log_time_s, name) active controller
    switches: list = field(default_factory=list)      # the manager's switch events (dicts)
    counts: dict = field(default_factory=dict)


@dataclass
class LapSeries:
    """One lap of a run, ready to plot: `series` has the keys of `plots.lap.plot_lap_series`."""

    time_s: np.ndarray
    series: dict
    info: dict
    lap: int
    events: list            # (time in lap s, text, kind 'switch' | 'watchdog') in this lap
    controllers: list       # the active controllers of the whole run, in order


def _open(path):
    try:
        from thermal_mgmt.bag import open_bag
    except ImportError:  # pragma: no cover - the bag package ships with the project
        raise UserError('thermal_mgmt.bag is not available') from None
    return open_bag(path)


def _stamp_s(col):
    """Header stamps of a stamped column, s (float, as sec + nanosec * 1e-9)."""
    return col.field('stamp_sec', float) + col.field('stamp_nanosec', np.int64) * 1e-9


def _stamp_ns(col):
    return col.field('stamp_sec', np.int64) * 10**9 + col.field('stamp_nanosec', np.int64)


def _field(cols, topic, name='data', dtype=float):
    """One field of a recorded topic as an array (empty if the topic is not in the bag)."""
    col = cols.get(topic)
    return col.field(name, dtype) if col is not None else np.array([], dtype=dtype)


def _run_info(cols):
    """The run facts of the last /graph/start message ({} without one)."""
    col = cols.get(START_TOPIC)
    if not col:
        return {}
    try:
        return json.loads(col.messages[-1].data)
    except ValueError:
        return {}


def _log_messages(col):
    """(log time s, message) pairs of a column of rclpy messages."""
    return list(zip((col.log_time_ns * 1e-9).tolist(), col.messages))


def read_run(path):
    """Read the series of a run bag (UserError if it misses the topics the metrics need)."""
    wanted = list(NEEDED) + [START_TOPIC, topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD,
                             topics.PUMP_COMMAND, ACTIVE_TOPIC, topics.WATER_TEMPERATURE,
                             topics.PUMP_FLOW_STAMP, topics.SWITCH_EVENTS]
    with _open(path) as bag:
        present = {t.name for t in bag.topics()}
        missing = [t for t in NEEDED if t not in present]
        if missing:
            raise UserError(f'{path}: missing topic(s) {", ".join(missing)} '
                            '(not a graph run bag?)')
        resolved = sorted(t for t in present if t.startswith((topics.HEAD_POSITIONS + '/',
                                                              topics.HEAT_FLOW + '/')))
        wanted += resolved
        # a sensor that is not ideal: T_k is the solid's, the head topic the reading
        head_topic = TRUE_TOPIC if TRUE_TOPIC in present else topics.HEAD_TEMPERATURE
        if head_topic == TRUE_TOPIC:
            wanted.append(TRUE_TOPIC)
        # file order is each topic's receive order (no merge of chunks by time)
        cols = bag.columns([t for t in wanted if t in present])
    counts = {name: len(cols[name]) if name in cols else 0 for name in wanted}
    info = _run_info(cols)
    head = cols[head_topic]
    head_log_s = head.log_time_ns * 1e-9
    head_stamp_s = _stamp_s(head)
    order = np.lexsort((head_log_s, head_stamp_s))       # by stamp, then log time (stable)
    heat = cols[topics.HEAT_FLOW].field('data', float)
    n = min(order.size, heat.size)
    temperature = topics.celsius_to_kelvin(head.field('temperature', float)[order[:n]])
    stamps = head_stamp_s[order[:n]]
    stamps_ns = np.sort(_stamp_ns(head), kind='stable')
    answers_ns = (np.sort(_stamp_ns(cols[topics.PUMP_FLOW_STAMP]), kind='stable')
                  if topics.PUMP_FLOW_STAMP in cols else np.array([], dtype=np.int64))
    f_val = cols[topics.PUMP_FLOW].field('data', float)
    if info.get('lockstep'):
        flow = f_val[:n]
    else:
        # the last /pump/flow logged no later than T_{k+1}
        t_log = head_log_s[order]
        limits = np.concatenate([t_log[1:n + 1], np.full(max(n - (t_log.size - 1), 0), np.inf)])
        i = np.searchsorted(cols[topics.PUMP_FLOW].log_time_ns * 1e-9, limits[:n],
                            side='right') - 1
        flow = f_val[np.maximum(i, 0)] if f_val.size else np.full(n, np.nan)
    if flow.size < n:
        raise UserError(f'{path}: only {flow.size} /pump/flow samples for {n} steps')
    speed = _field(cols, topics.ENGINE_SPEED)
    load = _field(cols, topics.ENGINE_FULL_LOAD, dtype=bool)
    # The water temperature of step k goes out with the heat flow of step k, in order.
    water = topics.celsius_to_kelvin(_field(cols, topics.WATER_TEMPERATURE, 'temperature')[:n])
    positions, regions = _resolved(info, cols, resolved, stamps)
    command = cols.get(topics.PUMP_COMMAND)
    sensor = None
    if head_topic == TRUE_TOPIC:
        reading = cols[topics.HEAD_TEMPERATURE]
        by_stamp = dict(zip(_stamp_s(reading).tolist(), topics.celsius_to_kelvin(
            reading.field('temperature', float)).tolist()))
        sensor = np.array([by_stamp.get(stamp, np.nan) for stamp in stamps.tolist()])
    return RunSeries(info=info, temperature_k=temperature, heat_flow_w=heat[:n], flow_kg_s=flow,
                     stamps_s=stamps, speed_rpm=speed, full_load=load, water_temperature_k=water,
                     log_s=head_log_s[order[:n]], stamps_ns=stamps_ns,
                     answer_stamps_ns=answers_ns, positions_k=positions,
                     region_heat_flow_w=regions, sensor_k=sensor,
                     command=list(zip((command.log_time_ns * 1e-9).tolist(),
                                      command.field('data', float).tolist())) if command else [],
                     active=[(t, msg.data) for t, msg in _log_messages(cols[ACTIVE_TOPIC])]
                     if counts[ACTIVE_TOPIC] else [],
                     switches=_json_events(_log_messages(cols[topics.SWITCH_EVENTS])
                                           if counts[topics.SWITCH_EVENTS] else [], 'switch'),
                     counts=counts)


TIMING_KEYS = ('missed_periods', 'missed_pct', 'period_jitter_p50_ms', 'period_jitter_p99_ms',
               'period_jitter_max_ms', 'sensor_to_actuator_p99_ms')


def timing_metrics(series, dt_s=None):
    """Timing of a real-time (rate 1) run from its stamps, keys TIMING_KEYS; {} for other runs."""
    info = series.info
    if info.get('lockstep') or float(info.get('rate') or 1.0) != 1.0:
        return {}
    stamps = series.stamps_ns
    answers = series.answer_stamps_ns
    if stamps is None or stamps.size < 3 or answers is None or not answers.size:
        return {}
    period = int(round(float(dt_s or info.get('dt_s') or 0.01) * 1e9))
    intervals = np.diff(stamps)
    jitter_ms = np.abs(intervals - period) / 1e6
    skipped = np.where(intervals > 1.5 * period, np.rint(intervals / period) - 1, 0).sum()
    first = np.searchsorted(answers, stamps[:-1], side='left')   # first answer at or after s_k
    answered = first < answers.size
    never = np.iinfo(np.int64).max
    answer = np.where(answered, answers[np.minimum(first, answers.size - 1)], never)
    stale = int((answer >= stamps[1:]).sum())
    latency_ms = (answer[answered] - stamps[:-1][answered]) / 1e6
    periods = int(intervals.size + skipped)
    missed = int(skipped) + stale
    return {'missed_periods': missed, 'missed_pct': 100.0 * missed / periods,
            'period_jitter_p50_ms': float(np.percentile(jitter_ms, 50)),
            'period_jitter_p99_ms': float(np.percentile(jitter_ms, 99)),
            'period_jitter_max_ms': float(jitter_ms.max()),
            'sensor_to_actuator_p99_ms': float(np.percentile(latency_ms, 99))
            if latency_ms.size else float('nan'),
            'periods': periods, 'stale_steps': stale, 'skipped_periods': int(skipped)}


def _json_events(messages, kind):
    """The JSON documents of (log time, std_msgs/String) messages whose "event" is `kind`."""
    out = []
    for _, msg in messages:
        try:
            event = json.loads(msg.data)
        except ValueError:
            continue
        if isinstance(event, dict) and event.get('event') == kind:
            out.append(event)
    return out


def controllers_in_order(series):
    """The active controllers of a run in the order they were active (repeats collapsed)."""
    names = [name for _, name in series.active] or (
        [series.info['controller']] if series.info.get('controller') else [])
    return [name for i, name in enumerate(names) if i == 0 or name != names[i - 1]]


def switch_marks(series, scored, dt):
    """(time in lap s, text, kind) of every controller switch within the steps `scored`.

    From the manager's switch events, placed by the step they took effect at (watchdog trips
    are kind 'watchdog'); a bag without them falls back to the active-controller topic, placed
    at the first step whose temperature was logged after the change.
    """
    marks = []
    if series.switches:
        for event in series.switches:
            step = event.get('step')
            if isinstance(step, int) and scored.start <= step < scored.stop:
                kind = 'watchdog' if str(event.get('reason', '')).startswith('watchdog') \
                    else 'switch'
                text = f'{"watchdog " if kind == "watchdog" else ""}-> {event.get("active")}'
                marks.append(((step - scored.start) * dt, text, kind))
        return marks
    for t, name in series.active[1:]:
        k = int(np.searchsorted(series.log_s, t))
        if scored.start <= k < scored.stop:
            marks.append(((k - scored.start) * dt, f'-> {name}', 'switch'))
    return marks


def _resolved(info, cols, names, stamps):
    """({position: T_k K}, {region: W}) of the steps of `stamps`, in the plant's order.

    A position's T_k is the message with the stamp of T_k (NaN if none was recorded); the region
    heat flows of step k are the k-th messages, as the heat flow's.
    """
    n = stamps.size
    plant = info.get('plant') or {}
    position_prefix, region_prefix = topics.HEAD_POSITIONS + '/', topics.HEAT_FLOW + '/'
    order = {name: i for i, name in enumerate(
        [position_prefix + p for p in plant.get('positions', [])]
        + [region_prefix + r for r in plant.get('regions', [])])}
    positions, regions = {}, {}
    for topic in sorted(names, key=lambda t: (order.get(t, len(order)), t)):
        col = cols[topic]
        if topic.startswith(position_prefix):
            by_stamp = dict(zip(_stamp_s(col).tolist(), topics.celsius_to_kelvin(
                col.field('temperature', float)).tolist()))
            positions[topic[len(position_prefix):]] = np.array(
                [by_stamp.get(stamp, np.nan) for stamp in stamps.tolist()])
        else:
            regions[topic[len(region_prefix):]] = col.field('data', float)[:n]
    return positions, regions


def resolved_metrics(series, scored):
    """(positions {name: lap statistics K}, heat_flow_by_region_kw) of a lap; empty if lumped."""
    from thermal_mgmt.model.plant_loop import position_metrics
    for name, values in list(series.positions_k.items()) + list(series.region_heat_flow_w.items()):
        if values.size < scored.stop or np.isnan(values[scored]).any():
            raise UserError(f'{name}: samples of the scored lap are missing from the bag '
                            '(recording cut short?)')
    names = list(series.positions_k)
    positions = position_metrics(names, [series.positions_k[k][scored] for k in names])
    regions = {name: float(values[scored].mean()) / 1e3
               for name, values in series.region_heat_flow_w.items()}
    return positions, regions


def _hydraulics(info, config):
    if config is not None:
        return config.hydraulics
    if 'hydraulics' in info:
        return HydraulicParams(**info['hydraulics'])
    from thermal_mgmt import paths
    from thermal_mgmt.model.params import load_config
    return load_config(paths.default_config_path()).hydraulics


def scored_lap(series, steps_per_lap=None, lap=None):
    """(slice of the steps of lap `lap` (1-based; default the last), lap, laps recorded)."""
    spl = int(steps_per_lap or series.info.get('steps_per_lap') or series.temperature_k.size)
    n = series.temperature_k.size
    if n < spl:
        raise UserError(f'the bag holds {n} steps, less than one lap ({spl} steps): '
                        'run cut short?')
    laps = min(n // spl, int(series.info.get('laps') or n // spl))
    lap = laps if lap is None else lap
    if not 1 <= lap <= laps:
        raise UserError(f'--lap {lap}: the bag holds {laps} complete lap(s) (allowed: 1..{laps})')
    return slice((lap - 1) * spl, lap * spl), lap, laps


def _period_s(series, config):
    return float(series.info.get('dt_s') or (config.control.period_s if config else 0.01))


def run_metrics(path, config=None, steps_per_lap=None, lap=None):
    """(metrics in the `simulate` schema, RunSeries) of one lap of a run bag (default the last).

    The RunSeries gets `scored_lap` (1-based), `laps_recorded` and `scored` (the steps' slice).
    """
    series = read_run(path)
    scored, series.scored_lap, series.laps_recorded = scored_lap(series, steps_per_lap, lap)
    flow = series.flow_kg_s[scored]
    if np.isnan(flow).any():
        raise UserError(f'{path}: no /pump/flow sample for some steps of the scored lap')
    spl = scored.stop - scored.start
    duration = float(series.info.get('lap_duration_s') or spl * _period_s(series, config))
    metrics = lap_metrics(series.temperature_k[scored], flow, series.heat_flow_w[scored],
                          duration, _hydraulics(series.info, config))
    series.scored = scored
    return metrics, series


def lap_series(path, config=None, lap=None):
    """One lap of a run bag as a LapSeries (for `plot`): switches and watchdog trips marked."""
    series = read_run(path)
    scored, lap, _ = scored_lap(series, None, lap)
    dt = _period_s(series, config)
    steps = np.arange(scored.start, scored.stop)
    out = {'temperature_k': series.temperature_k[scored], 'flow_kg_s': series.flow_kg_s[scored],
           'heat_flow_w': series.heat_flow_w[scored]}
    if series.water_temperature_k.size >= scored.stop:
        out['water_temperature_k'] = series.water_temperature_k[scored]
    if series.full_load.size >= scored.stop:
        out['full_load'] = series.full_load[scored]
    if len(series.command) >= scored.stop:
        out['command_kg_s'] = np.array([value for _, value in series.command[scored]])
    if series.positions_k and all(v.size >= scored.stop for v in series.positions_k.values()):
        out['positions_k'] = {name: v[scored] for name, v in series.positions_k.items()}
    return LapSeries((steps - scored.start) * dt, out, series.info, lap,
                     switch_marks(series, scored, dt), controllers_in_order(series))


def lap_from_bag(path, dt_s):
    """(Lap, run info) from a bag's recorded operating points (k-th message = step k).

    With the launcher's run info, the first lap's steps; otherwise every recorded step as one lap.
    The lap closes on its first sample, so `lap.step_samples(k, dt)` returns the recorded values.
    """
    with _open(path) as bag:
        present = {t.name for t in bag.topics()}
        for needed in (topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD):
            if needed not in present:
                raise UserError(f'{path}: no {needed} recorded: cannot replay its lap')
        cols = bag.columns([topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD, START_TOPIC])
    speed = cols[topics.ENGINE_SPEED].field('data', float).tolist()
    load = cols[topics.ENGINE_FULL_LOAD].field('data', bool).tolist()
    info = _run_info(cols)
    n = min(len(speed), len(load))
    spl = int(info.get('steps_per_lap') or n)
    if info.get('dt_s') and abs(float(info['dt_s']) - dt_s) > 1e-12:
        raise UserError(f'{path}: recorded with a {info["dt_s"]} s period, replay uses {dt_s} s')
    if n < spl or spl < 2:
        raise UserError(f'{path}: {n} recorded operating points, a lap needs {spl}')
    speed, load = speed[:spl] + speed[:1], load[:spl] + load[:1]
    lap = Lap(np.arange(spl + 1) * dt_s, np.asarray(speed, dtype=float),
              np.asarray(load, dtype=bool), source=f'{path} (replayed lap)')
    return lap, info
