"""PID Monte Carlo (paper section "Monte Carlo simulation") on any plant.

(kP, kI, kD) sampled space-filling in a box (`sampling`: scrambled Sobol seeded by --seed, or a
seeded Latin hypercube; scipy.stats.qmc's points), each set run through the plant's `run_sets`
(the lumped `Simulator`'s compiled, parallel, metrics-only sets; a `DetailedStudy`'s runs) in
chunks, so memory is bounded by the chunk and not by the number of sets.

Combined score of a set (lower is better), stated here and in the CLI help:
    score = n(std_temperature_k) + n(|mean_temperature_k - target|) + n(mean_hydraulic_power_w)
with n(x) = (x - min x) / (max x - min x) over all samples of the run (0 where all are equal):
equal weight to the spread, the lap-mean offset (kI = 0 leaves one) and the pumping cost.
"""
import numpy as np

from thermal_mgmt import sampling
from thermal_mgmt.control.strategies import PID_STRATEGIES
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.metric_rows import row_columns
from thermal_mgmt.model.metrics import METRIC_KEYS
from thermal_mgmt.studies.numbers import parse_number

GAINS = ('kp', 'ki', 'kd')
GAIN_COLUMNS = ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k')
# Default sampling box: around the paper's gains (kP -1.4, kI -0.05, kD -1.0) and the ranges of
# its Monte Carlo figures; all non-positive (the paper's sign convention: hotter -> more flow).
DEFAULT_RANGES = {'kp': (-3.0, 0.0), 'ki': (-0.3, 0.0), 'kd': (-2.0, 0.0)}
GAIN_UNITS = {'kp': 'kg/(K s)', 'ki': 'kg/(K s^2)', 'kd': 'kg/K'}
SAMPLERS = ('sobol', 'lhs')
MAX_SAMPLES = 10_000_000

# Monte Carlo table columns: the metrics schema and the lap-to-lap change of the temperature
# metrics (`simulate`'s lap_change_k; NaN with one lap). A set is periodic when it is at most
# PERIODIC_TOLERANCE_K.
MC_KEYS = METRIC_KEYS + ('lap_change_k',)


def parse_gain_range(text, gain):
    """A:B for a gain (A < B <= 0, the paper's negative convention) -> (A, B)."""
    option = f'--{gain}'
    parts = str(text).split(':')
    if len(parts) != 2:
        raise UserError(f'{option} "{text}": expected A:B with A < B <= 0 ({GAIN_UNITS[gain]})')
    low, high = (parse_number(p, f'{option} "{text}"') for p in parts)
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
