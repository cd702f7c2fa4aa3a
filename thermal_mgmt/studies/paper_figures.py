"""The paper's detailed-model findings, computed on both plants from one config and lap.

`paper_figures` runs what the findings need (PID with the config's gains at both flow limits and
inside the range, feed-forward and feed-forward + PID, the mechanical reference calibrated to the
config's reference maximum at the command position) and returns the figures by name.
test/test_detailed_paper.py asserts them, tools/detailed_findings.py writes them to
docs/detailed_findings.md and `bench/bench_detailed.py --paper` prints them. A paper harness over
the plants, not physics: the detailed plant itself is `thermal_mgmt.model.detailed`.
"""

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from thermal_mgmt.control.strategies import FEEDFORWARD_STRATEGIES
from thermal_mgmt.model.detailed.study import DetailedStudy, detailed_payload
from thermal_mgmt.model.metrics import heat_saving
from thermal_mgmt.model.simulate import Simulator

LOW_TARGET_K, HIGH_TARGET_K = 340.0, 600.0  # beyond both flow limits: the range's ends
INNER_TARGETS_K = (400.0, 420.0, 440.0)
FF_TARGET_K = 420.0
REACCELERATION_S = 3.0  # the first seconds of every full-load phase after coasting
NEAR_CHAMBER = (
    'indy_2',
    'indy_3',
    'indy_4',
    'intake_deck_1',
    'intake_deck_2',
    'intake_deck_3',
    'intake_deck_4',
)


def _mean(run):
    return run.metrics['mean_temperature_k']


def _std(run):
    return run.metrics['std_temperature_k']


_PLANTS = {}   # per worker process: the plant of the tasks' (config, detailed params)


def _task(args):
    """One detailed run in a worker process.

    The plant is built once per worker (its ROM from the on-disk cache); every run starts from
    `plant.start`, so the runs share no state.
    """
    config, lap, detailed, (kind, value) = args
    from thermal_mgmt.model.detailed.plant import DetailedPlant
    key = pickle.dumps((config, detailed))
    if key not in _PLANTS:
        _PLANTS[key] = DetailedPlant(config, detailed=detailed)
    study = DetailedStudy(config, lap, _PLANTS[key])
    if kind == 'reference':
        ratio = study.mechanical_ratio(config.control.reference_max_temperature_k, guess=value)
        return study.run('mechanical', ratio=ratio), study.calibration_laps
    return study.run(kind, target_k=value)


def phase_saving_kw(run, reference, dt_s):
    """(mean saving kW under coasting, mean saving kW in the re-accelerations) of a run.

    Re-acceleration: the first REACCELERATION_S of every full-load phase that follows coasting.
    """
    full = np.asarray(reference.series['full_load'], dtype=bool)
    saving = (reference.series['heat_flow_w'] - run.series['heat_flow_w']) / 1e3
    starts = np.flatnonzero(full[1:] & ~full[:-1]) + 1
    window = np.zeros(full.size, dtype=bool)
    for k in starts:
        window[k:k + int(round(REACCELERATION_S / dt_s))] = True
    window &= full
    return float(saving[~full].mean()), float(saving[window].mean())


def paper_figures(config, lap, plant, workers=None):
    """A dict of the section-4 figures (detailed and lumped).

    The detailed runs are independent (each from `plant.start`), so they run in `workers`
    processes (default: the pool's, one per core); the mechanical reference's calibration is
    the longest chain (about as long as the other eight runs together), so it goes first.
    """
    study = DetailedStudy(config, lap, plant)
    reference_max = config.control.reference_max_temperature_k
    lumped = Simulator(config, lap)
    lumped_ratio = lumped.mechanical_ratio(reference_max)
    l_ref = lumped.run('mechanical', ratio=lumped_ratio)
    targets = (LOW_TARGET_K, *INNER_TARGETS_K, HIGH_TARGET_K)
    tasks = ([('reference', lumped_ratio)] + [('pid', t) for t in targets]
             + [('feedforward', FF_TARGET_K), ('ff_pid', FF_TARGET_K)])
    context = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        results = list(pool.map(_task, [(config, lap, plant.params, t) for t in tasks]))
    reference, calibration_laps = results[0]
    runs = dict(zip(targets, results[1:1 + len(targets)]))
    ff, ff_pid = results[-2:]
    l_runs = {t: lumped.run('pid', target_k=t) for t in targets}
    l_ff, l_ff_pid = (lumped.run(s, target_k=FF_TARGET_K) for s in FEEDFORWARD_STRATEGIES)

    top = detailed_payload(study, runs[HIGH_TARGET_K], reference)
    by_region = top['heat_saving_by_region_kw']
    total = sum(by_region.values())
    series = dict(zip(plant.position_names, runs[420.0].position_series_k))
    command = series[plant.command_position]

    def slope(r):
        return (_std(r[INNER_TARGETS_K[-1]]) - _std(r[INNER_TARGETS_K[0]])) / (
            INNER_TARGETS_K[-1] - INNER_TARGETS_K[0]
        )

    coasting_kw, _ = phase_saving_kw(runs[HIGH_TARGET_K], reference, study.dt_s)
    _, reacceleration_kw = phase_saving_kw(ff_pid, reference, study.dt_s)
    return {
        'coasting_saving_kw': coasting_kw,
        'reacceleration_saving_kw': reacceleration_kw,
        'boiling_at_high': runs[HIGH_TARGET_K].boiling,
        'boiling_reference': reference.boiling,
        'reference_max_k': reference.metrics['max_temperature_k'],
        'reference_calibration_laps': calibration_laps,
        'laps': study.laps,
        'reference_std_k': _std(reference),
        'feasible_range_k': _mean(runs[HIGH_TARGET_K]) - _mean(runs[LOW_TARGET_K]),
        'feasible_low_k': _mean(runs[LOW_TARGET_K]),
        'feasible_high_k': _mean(runs[HIGH_TARGET_K]),
        'lumped_feasible_range_k': _mean(l_runs[HIGH_TARGET_K]) - _mean(l_runs[LOW_TARGET_K]),
        'flow_at_low_kg_s': runs[LOW_TARGET_K].metrics['mean_flow_kg_s'],
        'flow_at_high_kg_s': runs[HIGH_TARGET_K].metrics['mean_flow_kg_s'],
        'saving_kw': top['metrics']['heat_saving_kw'],
        'saving_share': top['heat_saving_share'],
        'lumped_saving_kw': heat_saving(l_runs[HIGH_TARGET_K].metrics, l_ref.metrics)[0],
        'saving_by_region_kw': by_region,
        'saving_share_ports_liners': (by_region['exhaust_ports'] + by_region['liners']) / total,
        'saving_share_deck': by_region['deck'] / total,
        'saving_share_valves_seats': by_region['valves_seats'] / total,
        'std_by_target_k': {t: _std(r) for t, r in runs.items()},
        'lumped_std_by_target_k': {t: _std(r) for t, r in l_runs.items()},
        'lumped_reference_std_k': _std(l_ref),
        'std_slope': slope(runs),
        'lumped_std_slope': slope(l_runs),
        'correlation_with_command': {
            n: float(np.corrcoef(command, series[n])[0, 1]) for n in plant.position_names
        },
        'ff_gap_k': _std(ff) - _std(ff_pid),
        'lumped_ff_gap_k': _std(l_ff) - _std(l_ff_pid),
        'heat_to_water_reference_kw': reference.metrics['mean_heat_flow_kw'],
    }
