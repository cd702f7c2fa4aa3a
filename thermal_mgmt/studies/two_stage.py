"""The paper's two stages side by side: lumped tuning, then validation on a second plant.

Pure logic (no argparse, no plotting): `thermal_mgmt.cli.twostage` parses and writes,
`thermal_mgmt.plots.twostage` draws.

Cases: the paper's strategies (mechanical as the reference, feed-forward, PID and feed-forward +
PID with the config's gains, anticyclical = feed-forward + PID with the coasting target raised by
a fixed offset) and the best gain sets of a lumped Monte Carlo (its strategy, its ranking by the
combined score). Every case runs at every target on both plants through `PlantLoop` (the same
closed loop and laws on either plant), each run one independent batch task, each plant's runs
started as `simulate --plant` starts them (`Plant.start`; the detailed plant with
`DetailedStudy`'s warm-up laps). The mechanical
reference of each plant is calibrated so that its lap maximum at the command position equals the
reference maximum (config, 407 K), and every run's heat saving (total and per region) is taken
against the reference of its own plant.

A target is feasible on a plant when the lap mean at the command position is within
FEASIBLE_TOLERANCE_K of the lap mean of the target (anticyclical: full-load and coasting targets
weighted by their time); the feasible range of a case is max - min of its lap mean over the
targets (the definition of `sweep`).
"""
import csv
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from thermal_mgmt.control import strategies
from thermal_mgmt.control.strategies import PID_STRATEGIES
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.metrics import METRIC_KEYS, heat_saving

FEASIBLE_TOLERANCE_K = 1.0
DEFAULT_COASTING_OFFSET_K = 20.0   # anticyclical: +20 K while coasting (issue 9's comparisons)
MC_RUN_FILE = 'montecarlo.json'
MC_BEST_FILE = 'best.csv'


@dataclass(frozen=True)
class Case:
    """One controller set-up: a strategy, its gains (None: the config's) and coasting offset."""

    label: str
    strategy: str
    gains: tuple = None            # (kp_kg_k_s, ki_kg_k_s2, kd_kg_k)
    coasting_offset_k: float = 0.0


def paper_cases(coasting_offset_k=DEFAULT_COASTING_OFFSET_K):
    """The paper's controlled strategies (the mechanical pump is the reference, not a case)."""
    return [Case('feedforward', 'feedforward'), Case('pid', 'pid'), Case('ff_pid', 'ff_pid'),
            Case('anticyclical', 'ff_pid', coasting_offset_k=coasting_offset_k)]


def read_montecarlo(directory, top):
    """(run facts of `montecarlo.json`, the `top` best Cases by combined score) of an MC_DIR."""
    if not os.path.isdir(directory):
        raise UserError(f'--from {directory}: no such directory (give the --out of montecarlo)')
    facts_path = os.path.join(directory, MC_RUN_FILE)
    best_path = os.path.join(directory, MC_BEST_FILE)
    for path in (facts_path, best_path):
        if not os.path.isfile(path):
            raise UserError(f'--from {directory}: no {os.path.basename(path)} (not the --out of '
                            f'montecarlo, or written before montecarlo recorded its run facts)')
    try:
        with open(facts_path, encoding='utf-8') as stream:
            facts = json.load(stream)
        strategy, target = str(facts['strategy']), float(facts['target_k'])
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f'{facts_path}: not a montecarlo run file ({exc})') from None
    if strategy not in PID_STRATEGIES:
        raise UserError(f'{facts_path}: strategy "{strategy}" '
                        f'(allowed: {", ".join(PID_STRATEGIES)})')
    cases = []
    try:
        with open(best_path, encoding='utf-8', newline='') as stream:
            for row in csv.DictReader(stream):
                if row['ranking'] != 'score' or len(cases) >= top:
                    continue
                gains = tuple(float(row[k]) for k in ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k'))
                if not all(math.isfinite(g) and g <= 0 for g in gains):
                    raise ValueError(f'gains {gains} are not finite and <= 0')
                cases.append(Case(f'mc{row["rank"]}', strategy, gains))
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f'{best_path}: not a montecarlo best.csv ({exc})') from None
    if top and not cases:
        raise UserError(f'{best_path}: no set ranked by score')
    facts['target_k'] = target
    return facts, cases


# ----------------------------------------------------------------------------- batch tasks
class _FromStart:
    """Runs on a plant as `simulate` runs the lumped plant: from `plant.start`, `laps` laps."""

    def __init__(self, config, lap, plant, dt_s, laps):
        from thermal_mgmt.model.plant_loop import PlantLoop
        self.config, self.lap, self.plant, self.laps = config, lap, plant, laps
        self.loop = PlantLoop(config, lap, plant, dt_s=dt_s)

    def run(self, strategy, **kwargs):
        """One run of `laps` laps from the plant's start; the PlantRun of the last."""
        self.plant.start(self.lap)
        return self.loop.run(strategy, laps=self.laps, **kwargs)

    def mechanical_ratio(self, max_temperature_k):
        """The ratio whose lap maximum at the command position is max_temperature_k."""
        from scipy.optimize import brentq
        pump = self.config.pump

        def excess(ratio):
            return (self.run('mechanical', ratio=ratio).metrics['max_temperature_k']
                    - max_temperature_k)
        low = pump.min_flow_kg_s / self.loop.speed_rpm.max()
        high = pump.max_flow_kg_s / self.loop.speed_rpm.min()
        if excess(low) < 0 or excess(high) > 0:
            raise UserError(f'--reference-max {max_temperature_k} K: the mechanical pump cannot '
                            f'reach it on the {self.plant.kind} plant within the flow limits')
        return brentq(excess, low, high, rtol=1e-6)   # ~1 mK on the maximum, ~10 runs


def _runner(config, lap, plant_kind, dt_s, laps):
    """Runs of one plant as `simulate --plant` makes them.

    The detailed plant: `DetailedStudy` (laps - 1 warm-up laps, its mechanical calibration);
    any other plant: `laps` laps. Both from `plant.start`.
    """
    from thermal_mgmt.model.factory import make_plant
    plant = make_plant(config, plant_kind)
    if hasattr(plant, 'steady_start'):
        from thermal_mgmt.model.detailed.study import DetailedStudy
        return DetailedStudy(config, lap, plant, dt_s=dt_s, warmup_laps=laps - 1)
    return _FromStart(config, lap, plant, dt_s, laps)


def _summary(runner, run, keep_series):
    out = {'metrics': run.metrics, 'positions': run.positions,
           'mean_target_k': float(np.mean(run.series['target_k'])),
           'command_position': runner.plant.command_position,
           'region_heat_kw': runner.loop.region_heat_kw(run)}
    if getattr(run, 'boiling', None) is not None:
        out['boiling'] = run.boiling
    if keep_series:
        out['series'] = {'time_s': run.time_s, 'positions_k': run.position_series_k,
                         'position_names': list(runner.plant.position_names),
                         'full_load': run.series['full_load'],
                         'target_k': run.series['target_k']}
    return out


def mechanical_reference(config, lap, plant_kind, dt_s, laps, max_temperature_k):
    """Task: the mechanical ratio whose lap maximum at the command position is the given one."""
    runner = _runner(config, lap, plant_kind, dt_s, laps)
    ratio = runner.mechanical_ratio(max_temperature_k)
    return {'ratio_kg_s_rpm': ratio,
            **_summary(runner, runner.run('mechanical', ratio=ratio), False)}


class _Snapshot:
    """A plant that keeps a copy of its state after `at_step` steps (for the field picture)."""

    def __init__(self, plant, at_step):
        self._plant, self._at, self._steps, self.state = plant, at_step, 0, None

    def __getattr__(self, name):
        return getattr(self._plant, name)

    @property
    def temperature_k(self):
        """The plant's T_k at the command position."""
        return self._plant.temperature_k

    def step(self, *args):
        """The plant's step; the state is copied once `at_step` steps are done."""
        result = self._plant.step(*args)
        self._steps += 1
        if self._steps == self._at:
            self.state = self._plant.get_state()
        return result


def run_case(config, lap, plant_kind, dt_s, laps, case, target_k, keep_series=False,
             field_time_s=None, field_cylinder=1):
    """Task: one case at one target on one plant; metrics, positions, region heat (kW).

    With `field_time_s` (time in the scored lap) and a plant that has a temperature field, the
    section through cylinder `field_cylinder` at that time is returned too (`section`).
    """
    pid = None
    if case.gains is not None:
        kp, ki, kd = case.gains
        pid = config.with_pid(kp_kg_k_s=kp, ki_kg_k_s2=ki, kd_kg_k=kd).control.pid
    runner = _runner(config, lap, plant_kind, dt_s, laps)
    plant, snapshot = runner.plant, None
    if field_time_s is not None and has_field(plant):
        at = (laps - 1) * runner.loop.steps_per_lap + int(round(field_time_s / runner.loop.dt_s))
        snapshot = runner.loop.plant = _Snapshot(plant, at)
    run = runner.run(case.strategy, target_k=target_k,
                     target_coasting_k=target_k + case.coasting_offset_k, pid_params=pid)
    runner.loop.plant = plant
    out = _summary(runner, run, keep_series)
    if snapshot is not None:
        out['section'] = dict(plant.section(field_cylinder, snapshot.state), time_s=field_time_s)
    return out


# ----------------------------------------------------------------------------- the field
def has_field(plant):
    """Whether the plant draws a section of its temperature field (`plant.section`)."""
    return callable(getattr(plant, 'section', None))


# ----------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class Study:
    """What to run: both plants, the cases, the targets, the lap set-up."""

    config: object
    lap: object
    plants: tuple                  # (lumped, validation plant kind)
    cases: tuple
    targets: tuple
    dt_s: float
    laps: int
    reference_max_k: float
    featured: str                  # the case whose runs keep their series (pictures)
    field_time_s: float = None     # time in the lap of the field section (featured case)
    field_cylinder: int = 1


def tasks(study):
    """(Task list, keys): the references first (the longest runs), then every case run."""
    from thermal_mgmt.batch import Task
    out, keys = [], []
    common = (study.config, study.lap)
    for plant in study.plants:
        out.append(Task(mechanical_reference, common + (plant, study.dt_s, study.laps,
                                                        study.reference_max_k)))
        keys.append((plant, 'mechanical', None))
    for plant in study.plants:
        for case in study.cases:
            for target in study.targets:
                featured = case.label == study.featured
                out.append(Task(run_case, common + (plant, study.dt_s, study.laps, case,
                                                    float(target)),
                                {'keep_series': featured,
                                 'field_time_s': study.field_time_s if featured else None,
                                 'field_cylinder': study.field_cylinder}))
                keys.append((plant, case.label, float(target)))
    return out, keys


def collect(study, keys, results):
    """The study's result document from the batch results (JSON-ready but for `series`)."""
    references, rows, series = {}, [], {}
    for (plant, label, target), result in zip(keys, results):
        if label == 'mechanical':
            references[plant] = result
    by_case = {case.label: case for case in study.cases}
    for (plant, label, target), result in zip(keys, results):
        if label == 'mechanical':
            continue
        case, ref = by_case[label], references[plant]
        saving_kw, share = heat_saving(result['metrics'], ref['metrics'])
        row = {'plant': plant, 'case': label, 'strategy': case.strategy,
               'kp_kg_k_s': case.gains[0] if case.gains else study.config.control.pid.kp_kg_k_s,
               'ki_kg_k_s2': case.gains[1] if case.gains else study.config.control.pid.ki_kg_k_s2,
               'kd_kg_k': case.gains[2] if case.gains else study.config.control.pid.kd_kg_k,
               'target_k': target, 'target_coasting_k': target + case.coasting_offset_k,
               **result['metrics'], 'heat_saving_kw': saving_kw, 'heat_saving_share': share,
               'feasible': abs(result['metrics']['mean_temperature_k']
                               - result['mean_target_k']) <= FEASIBLE_TOLERANCE_K,
               'command_position': result['command_position'], 'positions': result['positions'],
               'heat_flow_by_region_kw': result['region_heat_kw'],
               'heat_saving_by_region_kw': {
                   region: ref['region_heat_kw'][region] - kw
                   for region, kw in result['region_heat_kw'].items()}}
        if 'boiling' in result:
            row['boiling'] = result['boiling']
        if not strategies.BY_NAME[row['strategy']].uses_pid:
            row['kp_kg_k_s'] = row['ki_kg_k_s2'] = row['kd_kg_k'] = None
        rows.append(row)
        if 'series' in result:
            series[(plant, target)] = dict(result['series'], section=result.get('section'))
    return {
        'plants': list(study.plants), 'targets_k': list(map(float, study.targets)),
        'dt_s': study.dt_s, 'laps': study.laps, 'lap': study.lap.source,
        'config': study.config.source, 'feasible_tolerance_k': FEASIBLE_TOLERANCE_K,
        'featured_case': study.featured,
        'references': {plant: {'strategy': 'mechanical',
                               'max_temperature_k': study.reference_max_k,
                               'ratio_kg_s_rpm': ref['ratio_kg_s_rpm'],
                               'command_position': ref['command_position'],
                               **ref['metrics'], 'positions': ref['positions'],
                               'heat_flow_by_region_kw': ref['region_heat_kw']}
                       for plant, ref in references.items()},
        'rows': rows,
        'summary': summarise(study, rows, references),
    }, series


def summarise(study, rows, references):
    """Per plant and case: feasible range, highest feasible target, saving there, std figures."""
    out = {}
    for plant in study.plants:
        ref_std = references[plant]['metrics']['std_temperature_k']
        out[plant] = {}
        for case in study.cases:
            mine = [r for r in rows if r['plant'] == plant and r['case'] == case.label]
            means = [r['mean_temperature_k'] for r in mine]
            feasible = [r for r in mine if r['feasible']]
            top = max(feasible, key=lambda r: r['target_k']) if feasible else None
            best = min(mine, key=lambda r: r['std_temperature_k'])
            out[plant][case.label] = {
                'feasible_range_k': max(means) - min(means),
                'low_k': min(means), 'high_k': max(means),
                'highest_feasible_target_k': top['target_k'] if top else None,
                'heat_saving_at_highest_feasible_kw': top['heat_saving_kw'] if top else None,
                'heat_saving_share_at_highest_feasible': top['heat_saving_share'] if top else None,
                'heat_saving_by_region_at_highest_feasible_kw':
                    top['heat_saving_by_region_kw'] if top else None,
                'best_std_k': best['std_temperature_k'], 'best_std_target_k': best['target_k'],
                'best_std_below_mechanical_k': ref_std - best['std_temperature_k'],
                'std_at_highest_target_k': max(mine, key=lambda r: r['target_k'])[
                    'std_temperature_k'],
                'mechanical_std_k': ref_std,
            }
    return out


ROW_COLUMNS = (('plant', 'case', 'strategy', 'kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k', 'target_k',
                'target_coasting_k') + METRIC_KEYS
               + ('heat_saving_kw', 'heat_saving_share', 'feasible', 'command_position'))


def position_rows(rows):
    """Long-format rows (plant, case, target, position, mean, std, min, max K)."""
    for r in rows:
        for name, m in r['positions'].items():
            yield (r['plant'], r['case'], r['target_k'], name, m['mean_temperature_k'],
                   m['std_temperature_k'], m['min_temperature_k'], m['max_temperature_k'])


def region_rows(rows):
    """Long-format rows (plant, case, target, region, heat flow kW, heat saving kW)."""
    for r in rows:
        for name, kw in r['heat_flow_by_region_kw'].items():
            yield (r['plant'], r['case'], r['target_k'], name, kw,
                   r['heat_saving_by_region_kw'][name])


def featured_target(document, plant):
    """The highest feasible target of the featured case on `plant` (else its highest target)."""
    label = document['featured_case']
    mine = [r for r in document['rows'] if r['plant'] == plant and r['case'] == label]
    feasible = [r['target_k'] for r in mine if r['feasible']]
    return max(feasible) if feasible else max(r['target_k'] for r in mine)


def check_targets(targets):
    """Targets must be temperatures in K the loop accepts."""
    values = np.asarray(targets, dtype=float)
    if not ((values > 250.0) & (values < 1000.0)).all():
        raise UserError('--targets: targets must be temperatures in K within (250, 1000)')
    return tuple(float(v) for v in values)
