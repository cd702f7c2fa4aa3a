"""Target sweeps (paper section "Feasible temperature range") on any plant.

One lap simulation per target; the feasible mean-temperature range is max - min of the lap mean
over all targets; the std-limited range is max - min of the lap mean over the targets whose lap
std stays within the limit (6 K, what a mechanical pump also reaches). Pure logic: the CLI in
`thermal_mgmt.cli.studies` parses, calls and writes; `thermal_mgmt.plots.studies` draws.
"""
import math

import numpy as np

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.metrics import heat_saving
from thermal_mgmt.studies.numbers import parse_number

MAX_TARGETS = 2000


def parse_targets(text, option='--targets'):
    """START:STOP:STEP (K, STOP included when on the grid) -> array of targets."""
    parts = str(text).split(':')
    if len(parts) != 3:
        raise UserError(f'{option} "{text}": expected START:STOP:STEP in K, e.g. 380:470:5')
    start, stop, step = (parse_number(p, f'{option} "{text}"') for p in parts)
    if step <= 0:
        raise UserError(f'{option} "{text}": STEP must be > 0 K')
    if stop < start:
        raise UserError(f'{option} "{text}": STOP must be >= START')
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    if count > MAX_TARGETS:
        raise UserError(f'{option} "{text}": {count} targets, at most {MAX_TARGETS} allowed')
    return start + step * np.arange(count)


def range_of(rows, key='mean_temperature_k'):
    """{low_k, high_k, span_k, target_low_k, target_high_k, targets} of the rows' `key`."""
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
        'feasible_range': range_of(rows),
        'std_limited_range': range_of(within),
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
