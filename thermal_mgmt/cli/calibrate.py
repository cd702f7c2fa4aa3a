"""`thermal-mgmt calibrate --plant detailed`: fit the detailed plant's open parameters.

thermal_mgmt.model.detailed.calibration holds the parameters, bounds, targets and the steady
figures; this module runs the bounded least-squares fit with each Jacobian's evaluations as one
Dask batch (thermal_mgmt.batch) and writes the fitted params-file and the report.
"""
import json
import os
import re

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.plant_kinds import DETAILED

STEP = 0.02  # forward-difference step, as a share of each parameter's span


def register(subparsers):
    """Add `calibrate`."""
    p = subparsers.add_parser(
        'calibrate', help="fit the detailed plant's open parameters to the paper's 3D results",
        description="Fit the detailed plant's calibrated parameters, each inside its documented "
                    'bound, to the paper\'s feasible range (130 K, top near 510 K) and heat '
                    'saving (8 kW, 15 %), with the 407 K mechanical reference kept reachable, '
                    'from steady states of the full model (docs/detailed_model.md, '
                    '"Calibration"). Writes the params-file with the fitted values (--out) and '
                    'prints the fitted values, the figures, the residuals and the parameters '
                    'that ended at a bound.')
    p.add_argument('--plant', choices=(DETAILED,), default=DETAILED,
                   help='the plant to calibrate (detailed)')
    p.add_argument('--out', metavar='FILE',
                   help='write the detailed params-file with the fitted values here')
    p.add_argument('--report', metavar='FILE',
                   help='write the report (fitted values, bounds, figures, residuals, values at '
                        'a bound) as JSON here')
    p.add_argument('--detailed-config', metavar='FILE',
                   help='the detailed params-file to start from (default: the shipped one)')
    p.add_argument('--config', metavar='FILE', help='model params-file (default: shipped)')
    p.add_argument('--lap', metavar='FILE', help='lap CSV (default: the shipped lap)')
    p.add_argument('--max-evaluations', type=int, default=40, metavar='N',
                   help='at most N least-squares function evaluations (default 40)')
    p.add_argument('--workers', type=int, metavar='N', help='Dask workers (default: one per core)')
    p.add_argument('--scheduler', metavar='ADDRESS', help='a running Dask scheduler to use')
    p.add_argument('--json', action='store_true', help='print the report as JSON')
    p.set_defaults(func=run)


def _task(config, detailed, lap, values):
    from thermal_mgmt.model.detailed import calibration

    return calibration.evaluate(config, detailed, lap, values)


def fitted_yaml(text, params):
    """The params-file text with each calibrated key's value replaced (comments kept, aligned)."""
    from thermal_mgmt.model.detailed.calibration import PARAMETERS

    for p in PARAMETERS:
        value = f'{getattr(params, p.section)[p.key]:.4g}'
        pattern = re.compile(rf'^(\s+{re.escape(p.key)}:\s*)([^#\s]+)(\s*)(.*)$', re.M)
        if not pattern.search(text):
            raise UserError(f'calibrate: {p.section}.{p.key} not found in the params-file')

        def put(m):
            width = len(m.group(2)) + len(m.group(3))   # the comment stays where it was
            return f'{m.group(1)}{value.ljust(width - 1)} {m.group(4)}'.rstrip()
        text = pattern.sub(put, text, count=1)
    return text


def run(args):
    """Fit, print, write."""
    import numpy as np
    from scipy.optimize import least_squares

    from thermal_mgmt.batch import Cluster, Task
    from thermal_mgmt.cli.output import print_json, progress
    from thermal_mgmt.model.detailed import calibration as cal
    from thermal_mgmt.model.detailed.params import load_detailed
    from thermal_mgmt.model.detailed.plant import default_detailed_path
    from thermal_mgmt.model.lap import load_lap
    from thermal_mgmt.model.params import load_config
    from thermal_mgmt.paths import default_config_path, default_lap_path

    if args.max_evaluations < 1:
        raise UserError(f'--max-evaluations {args.max_evaluations}: must be at least 1')
    for option, path in (('--out', args.out), ('--report', args.report)):
        # before the fit, not after it: a wrong path must not cost the minutes of the fit
        if path and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise UserError(f'{option} {path}: directory {os.path.dirname(os.path.abspath(path))}'
                            ' does not exist')
    config = load_config(args.config or default_config_path())
    detailed_path = args.detailed_config or default_detailed_path()
    detailed = load_detailed(detailed_path)
    lap = load_lap(args.lap or default_lap_path())
    low = np.array([p.low for p in cal.PARAMETERS])
    span = np.array([p.high for p in cal.PARAMETERS]) - low
    start = np.array([getattr(detailed, p.section)[p.key] for p in cal.PARAMETERS])
    start = np.clip((start - low) / span, 0.0, 1.0)
    cache = {}

    with Cluster(args.workers, args.scheduler) as cluster, \
            progress(args.max_evaluations, 'calibrate', unit='set') as bar:
        def figures(points):
            todo = [tuple(x) for x in points if tuple(x) not in cache]
            tasks = [Task(_task, (config, detailed, lap, tuple(low + span * np.array(x))))
                     for x in todo]
            for x, result in zip(todo, cluster.run(tasks, progress=bar.update)):
                cache[x] = result
            return [cache[tuple(x)] for x in points]

        def fun(x):
            return cal.residuals(figures([x])[0])

        def jac(x):
            x = np.asarray(x)
            steps = [np.clip(x + STEP * e * (1 if x[i] + STEP <= 1 else -1), 0, 1)
                     for i, e in enumerate(np.eye(x.size))]
            base, *shifted = figures([x, *steps])
            r0 = cal.residuals(base)
            return np.column_stack([(cal.residuals(f) - r0) / (s[i] - x[i])
                                    for i, (f, s) in enumerate(zip(shifted, steps))])

        fit = least_squares(fun, start, jac=jac, bounds=(0.0, 1.0),
                            max_nfev=args.max_evaluations, x_scale=1.0)
        best = low + span * fit.x
        final = figures([fit.x])[0]
    params = detailed.with_values({(p.section, p.key): float(v)
                                   for p, v in zip(cal.PARAMETERS, best)})
    report = {
        'fitted': {f'{p.section}.{p.key}': float(v) for p, v in zip(cal.PARAMETERS, best)},
        'bounds': {f'{p.section}.{p.key}': [p.low, p.high, p.source] for p in cal.PARAMETERS},
        'figures': final,
        'targets': {t.name: t.value for t in cal.TARGETS},
        'residuals': dict(zip([t.name for t in cal.TARGETS]
                              + ['reference_reachable', 'jet_htc_bound'],
                              map(float, cal.residuals(final)))),
        'at_bounds': cal.at_bounds(best),
        'evaluations': len(cache),
    }
    if args.out:
        from thermal_mgmt.atomic import atomic_write_text
        report['out'] = str(args.out)
        with open(detailed_path) as f:
            text = fitted_yaml(f.read(), params)
        atomic_write_text(args.out, text)
    if args.report:
        from thermal_mgmt.atomic import atomic_write_text
        atomic_write_text(args.report, json.dumps(report, indent=2, sort_keys=True) + '\n')
    if args.json:
        print_json(report)
    else:
        for key, value in report['fitted'].items():
            print(f'{key:<36} {value:.4g}')
        for key, value in final.items():
            print(f'{key:<36} {value:.4g}')
        print('at bounds: ' + ('; '.join(report['at_bounds']) or 'none'))
        if args.out:
            print(f'written: {args.out}')
    return 0
