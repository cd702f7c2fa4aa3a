"""The anticyclical targets study (paper: a higher coasting target smooths the temperature).

Pure logic: the CLI in `thermal_mgmt.cli.studies` parses, calls and writes;
`thermal_mgmt.plots.studies` draws.
"""
from thermal_mgmt.errors import UserError
from thermal_mgmt.studies.numbers import parse_number


def parse_pair(text):
    """'FULL:COASTING' (K) -> (full-load target, coasting target)."""
    parts = str(text).split(':')
    if len(parts) != 2:
        raise UserError(f'--pair "{text}": expected FULL:COASTING in K, e.g. 395:415')
    full, coasting = (parse_number(p, f'--pair "{text}"') for p in parts)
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
