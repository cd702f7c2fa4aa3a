"""Offline studies over the lumped model: target sweeps (feasible range) and PID Monte Carlo.

Pure logic (no argparse, no plotting): the CLI in `thermal_mgmt.cli.studies` parses, calls these
and writes; `thermal_mgmt.plots.studies` draws the figures.

Sweep (paper section "Feasible temperature range"): one lap simulation per target; the feasible
mean-temperature range is max - min of the lap mean over all targets; the std-limited range is
max - min of the lap mean over the targets whose lap std stays within the limit (6 K, what a
mechanical pump also reaches).

Monte Carlo (paper section "Monte Carlo simulation"): (kP, kI, kD) sampled space-filling in a box
(`sampling`: scrambled Sobol seeded by --seed, or a seeded Latin hypercube; scipy.stats.qmc's
points), each set run through `Simulator.run_sets` (compiled, parallel, metrics only) in chunks,
so memory is bounded by the chunk and not by the number of sets.

Combined score of a set (lower is better), stated here and in the CLI help:
    score = n(std_temperature_k) + n(|mean_temperature_k - target|) + n(mean_hydraulic_power_w)
with n(x) = (x - min x) / (max x - min x) over all samples of the run (0 where all are equal):
equal weight to the spread, the lap-mean offset (kI = 0 leaves one) and the pumping cost.
"""
import math
import re

import numpy as np

from thermal_mgmt import sampling
from thermal_mgmt.control.strategies import PID_STRATEGIES
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.metric_rows import row_columns
from thermal_mgmt.model.metrics import METRIC_KEYS, heat_saving

GAINS = ('kp', 'ki', 'kd')
GAIN_COLUMNS = ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k')
# Default sampling box: around the paper's gains (kP -1.4, kI -0.05, kD -1.0) and the ranges of
# its Monte Carlo figures; all non-positive (the paper's sign convention: hotter -> more flow).
DEFAULT_RANGES = {'kp': (-3.0, 0.0), 'ki': (-0.3, 0.0), 'kd': (-2.0, 0.0)}
GAIN_UNITS = {'kp': 'kg/(K s)', 'ki': 'kg/(K s^2)', 'kd': 'kg/K'}
SAMPLERS = ('sobol', 'lhs')
MAX_TARGETS = 2000
MAX_SAMPLES = 10_000_000

# Monte Carlo table columns: the metrics schema and the lap-to-lap change of the temperature
# metrics (`simulate`'s lap_change_k; NaN with one lap). A set is periodic when it is at most
# PERIODIC_TOLERANCE_K.
MC_KEYS = METRIC_KEYS + ('lap_change_k',)
_NUMBER = r'[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?'


def _number(text, what):
    if not re.fullmatch(_NUMBER, text.strip()):
        raise UserError(f'{what}: "{text}" is not a number')
    value = float(text)
    if not math.isfinite(value):
        raise UserError(f'{what}: "{text}" is not finite')
    return value


def parse_targets(text, option='--targets'):
    """START:STOP:STEP (K, STOP included when on the grid) -> array of targets."""
    parts = str(text).split(':')
    if len(parts) != 3:
        raise UserError(f'{option} "{text}": expected START:STOP:STEP in K, e.g. 380:470:5')
    start, stop, step = (_number(p, f'{option} "{text}"') for p in parts)
    if step <= 0:
        raise UserError(f'{option} "{text}": STEP must be > 0 K')
    if stop < start:
        raise UserError(f'{option} "{text}": STOP must be >= START')
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    if count > MAX_TARGETS:
        raise UserError(f'{option} "{text}": {count} targets, at most {MAX_TARGETS} allowed')
    return start + step * np.arange(count)


def parse_gain_range(text, gain):
    """A:B for a gain (A < B <= 0, the paper's negative convention) -> (A, B)."""
    option = f'--{gain}'
    parts = str(text).split(':')
    if len(parts) != 2:
        raise UserError(f'{option} "{text}": expected A:B with A < B <= 0 ({GAIN_UNITS[gain]})')
    low, high = (_number(p, f'{option} "{text}"') for p in parts)
    if not low < high:
        raise UserError(f'{option} "{text}": A must be < B')
    if high > 0:
        raise UserError(f'{option} "{text}": gains must be <= 0 (error = target - temperature; '
                        f'hotter means more flow)')
    return low, high


def metrics_table(rows, duration_s):
    """run_sets output (n, N_METRICS) -> (n, len(MC_KEYS)) in MC_KEYS order, heat in kW."""
    rows = np.asarray(rows, dtype=float)
    columns = row_columns()
    out = np.empty((rows.shape[0], len(MC_KEYS)))
    for j, key in enumerate(MC_KEYS):
        if key == 'duration_s':
            out[:, j] = duration_s
        else:
            out[:, j] = rows[:, columns[key]]
            if key == 'mean_heat_flow_kw':
                out[:, j] /= 1e3
    return out


def _range_of(rows, key='mean_temperature_k'):
    if not rows:
        return None
    values = [r[key] for r in rows]
    return {'low_k': min(values), 'high_k': max(values), 'span_k': max(values) - min(values),
            'target_low_k': min(r['target_k'] for r in rows),
            'target_high_k': max(r['target_k'] for r in rows), 'targets': len(rows)}


def sweep(study, strategy, targets, coasting_offset_k=0.0, std_limit_k=6.0, pid_params=None,
          reference_max_k=None, progress=None, run_facts=None):
    """Run a strategy at every target: rows, feasible and std-limited range, mechanical reference.

    `study` is any plant's: the lumped `Simulator` or a `DetailedStudy` (the 3D head, an FMU):
    `mechanical_ratio(max)` and `run(strategy, target_k=, target_coasting_k=, pid_params=,
    ratio=)` with the run's `metrics`. The mechanical reference is calibrated to
    `reference_max_k` (lap maximum) on the same lap, and each row carries its heat saving
    against it. `run_facts(run, reference_run)`, when given, adds a plant's own keys to each row
    (and `run_facts(reference_run, None)` to the reference): positions, heat by region.
    """
    if not std_limit_k > 0 or not math.isfinite(std_limit_k):
        raise UserError(f'--std-limit {std_limit_k}: must be a finite number > 0 K')
    if not math.isfinite(coasting_offset_k):
        raise UserError(f'--target-coasting-offset {coasting_offset_k}: must be finite')
    if reference_max_k is None:
        reference_max_k = study.config.control.reference_max_temperature_k
    ratio = study.mechanical_ratio(reference_max_k)
    reference_run = study.run('mechanical', ratio=ratio)
    reference = reference_run.metrics
    rows = []
    for target in targets:
        result = study.run(strategy, target_k=float(target),
                           target_coasting_k=float(target) + coasting_offset_k,
                           pid_params=pid_params)
        saving_kw, share = heat_saving(result.metrics, reference)
        rows.append({'target_k': float(target),
                     'target_coasting_k': float(target) + coasting_offset_k,
                     **result.metrics, 'heat_saving_kw': saving_kw, 'heat_saving_share': share,
                     **(run_facts(result, reference_run) if run_facts else {})})
        if progress is not None:
            progress(1)
    within = [r for r in rows if r['std_temperature_k'] <= std_limit_k]
    contiguous = _contiguous_within(rows, std_limit_k)
    return {
        'strategy': strategy,
        'coasting_offset_k': coasting_offset_k,
        'std_limit_k': std_limit_k,
        'rows': rows,
        'feasible_range': _range_of(rows),
        'std_limited_range': _range_of(within),
        'std_limited_contiguous': contiguous,
        'reference': {'strategy': 'mechanical', 'max_temperature_k': reference_max_k,
                      'ratio_kg_s_rpm': ratio, **reference,
                      **(run_facts(reference_run, None) if run_facts else {})},
    }


def _contiguous_within(rows, limit):
    """Whether the targets within the std limit form one unbroken run of the sweep."""
    flags = [r['std_temperature_k'] <= limit for r in rows]
    if not any(flags):
        return True
    first, last = flags.index(True), len(flags) - 1 - flags[::-1].index(True)
    return all(flags[first:last + 1])


def sample_gains(samples, seed, ranges, sampler='sobol'):
    """(samples, 3) kP, kI, kD: scrambled Sobol (seeded) or Latin hypercube (seeded) in the box."""
    if not 1 <= samples <= MAX_SAMPLES:
        raise UserError(f'--samples {samples}: must be in 1..{MAX_SAMPLES}')
    if seed < 0:
        raise UserError(f'--seed {seed}: must be >= 0')
    if sampler == 'sobol':
        unit = sampling.sobol(samples, len(GAINS), seed)
    elif sampler == 'lhs':
        unit = sampling.latin_hypercube(samples, len(GAINS), seed)
    else:
        raise UserError(f'--sampler {sampler}: allowed: {", ".join(SAMPLERS)}')
    return sampling.scale(unit, [ranges[g][0] for g in GAINS], [ranges[g][1] for g in GAINS])


def gain_sets(kpkikd, pid_params):
    """run_sets rows from (n, 3) kP, kI, kD and the remaining PID parameters of pid_params."""
    from thermal_mgmt.model.simulate import gains_vector
    base = gains_vector(pid_params)
    sets = np.tile(base, (len(kpkikd), 1))
    sets[:, :3] = kpkikd
    return sets


def run_gain_sets(simulator, strategy, kpkikd, target_k, target_coasting_k=None, pid_params=None,
                  chunk=2048, progress=None):
    """Metrics table (n, len(MC_KEYS)) for the kP, kI, kD rows, chunked (bounded memory)."""
    if strategy not in PID_STRATEGIES:
        raise UserError(f'--strategy {strategy}: the Monte Carlo varies PID gains '
                        f'({" or ".join(PID_STRATEGIES)})')
    pid_params = pid_params or simulator.config.control.pid
    kpkikd = np.asarray(kpkikd, dtype=float)
    out = np.empty((len(kpkikd), len(MC_KEYS)))
    for start in range(0, len(kpkikd), chunk):
        part = gain_sets(kpkikd[start:start + chunk], pid_params)
        rows = simulator.run_sets(strategy, part, target_k, target_coasting_k)
        out[start:start + len(part)] = metrics_table(rows, simulator.lap.duration_s)
        if progress is not None:
            progress(len(part))
    return out


def column(table, key):
    """One metric column of a metrics table."""
    return table[:, MC_KEYS.index(key)]


def _normalise(values):
    span = values.max() - values.min()
    return (values - values.min()) / span if span > 0 else np.zeros_like(values)


def combined_score(table, target_k):
    """The combined score of the module docstring (lower is better)."""
    std = column(table, 'std_temperature_k')
    offset = np.abs(column(table, 'mean_temperature_k') - target_k)
    power = column(table, 'mean_hydraulic_power_w')
    return _normalise(std) + _normalise(offset) + _normalise(power)


def pareto_front(spread, cost):
    """Indices of the non-dominated points minimising both, sorted by increasing spread."""
    spread, cost = np.asarray(spread, float), np.asarray(cost, float)
    order = np.lexsort((cost, spread))
    front, best_cost = [], np.inf
    for i in order:
        if cost[i] < best_cost:
            front.append(i)
            best_cost = cost[i]
    return np.array(front, dtype=int)


def best_sets(table, target_k, count=10):
    """(indices by lowest std, indices by lowest combined score, scores), count each.

    With a lap-to-lap change in the table (two laps or more), only periodic sets are ranked
    (all sets when none is): a set still drifting is not scored on a transient lap.
    """
    from thermal_mgmt.model.simulate import PERIODIC_TOLERANCE_K
    score = combined_score(table, target_k)
    std = column(table, 'std_temperature_k')
    change = column(table, 'lap_change_k')
    eligible = change <= PERIODIC_TOLERANCE_K
    if not eligible.any():
        eligible = np.ones(len(table), dtype=bool)
    ranked = np.flatnonzero(eligible)
    by_std = ranked[np.argsort(std[ranked], kind='stable')[:count]]
    by_score = ranked[np.argsort(score[ranked], kind='stable')[:count]]
    return by_std, by_score, score


def parse_pair(text):
    """'FULL:COASTING' (K) -> (full-load target, coasting target)."""
    parts = str(text).split(':')
    if len(parts) != 2:
        raise UserError(f'--pair "{text}": expected FULL:COASTING in K, e.g. 395:415')
    full, coasting = (_number(p, f'--pair "{text}"') for p in parts)
    for value in (full, coasting):
        if not 250.0 < value < 1000.0:
            raise UserError(f'--pair "{text}": a target temperature in K must be in (250, 1000)')
    return full, coasting


def anticyclical_study(simulator, strategy, pairs, pid_params=None, progress=None):
    """Anticyclical targets against the constant target with the same lap mean.

    For each (full-load, coasting) pair: the anticyclical run, then the constant target whose
    lap mean equals the anticyclical lap mean (root-found to 1e-4 K), and both runs' metrics.
    The paper's claim (a higher coasting target smooths the temperature) holds for a pair when
    the anticyclical std is the lower one.
    """
    from scipy.optimize import brentq
    rows = []
    for full, coasting in pairs:
        anti = simulator.run(strategy, full, coasting, pid_params=pid_params)
        mean = anti.metrics['mean_temperature_k']

        def offset(target):
            run = simulator.run(strategy, target, target, pid_params=pid_params)
            return run.metrics['mean_temperature_k'] - mean
        low, high = mean - 30.0, mean + 30.0
        if offset(low) > 0 or offset(high) < 0:
            raise UserError(f'--pair {full:g}:{coasting:g}: no constant target within '
                            f'{low:.0f}..{high:.0f} K reaches the lap mean {mean:.2f} K')
        constant_k = brentq(offset, low, high, xtol=1e-4)
        constant = simulator.run(strategy, constant_k, constant_k, pid_params=pid_params)
        rows.append({
            'target_k': full, 'target_coasting_k': coasting, 'constant_target_k': constant_k,
            'anticyclical': dict(anti.metrics, periodic=anti.periodic),
            'constant': dict(constant.metrics, periodic=constant.periodic),
            'std_difference_k': (anti.metrics['std_temperature_k']
                                 - constant.metrics['std_temperature_k']),
        })
        if progress is not None:
            progress(1)
    return {'strategy': strategy, 'rows': rows,
            'anticyclical_smoother': [r['std_difference_k'] < 0 for r in rows]}
