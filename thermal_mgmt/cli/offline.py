"""`simulate` and `tune`: one strategy over a lap, and the linear design point.

`simulate` is one implementation for every plant: the lumped `Simulator` and a stepped plant's
`DetailedStudy` (the 3D head, an FMU; cli/detailed.py adds their keys, columns and tables) run the
same case the same way (`run_case`).
"""
import sys
from dataclasses import dataclass

import numpy as np

from thermal_mgmt.atomic import atomic_output
from thermal_mgmt.cli import detailed
from thermal_mgmt.cli.common import (
    add_model_options,
    temperature_option,
)
from thermal_mgmt.cli.output import CSV_COLUMNS, format_metrics, print_json
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.linear import controller_time_constants, kessler_gains, linearise
from thermal_mgmt.model.metrics import heat_saving
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path


def register(sub):
    """Add `simulate` and `tune`."""
    p = sub.add_parser('simulate', help='offline lap(s) with one strategy; prints the metrics',
                       description='Simulate N laps of one strategy; metrics over the last lap, '
                                   'heat saving against the mechanical pump calibrated on the '
                                   'same lap.')
    add_model_options(p)
    p.add_argument('--target', type=temperature_option, default=None, metavar='K',
                   help='target temperature (default: config control.target_k)')
    p.add_argument('--target-coasting', type=temperature_option, default=None, metavar='K',
                   help='target while coasting (anticyclical; default: same as --target)')
    p.add_argument('--match-max', type=temperature_option, default=None, metavar='K',
                   help='choose the target (mechanical: the ratio) so the lap maximum equals K; '
                        'a --target-coasting offset is kept')
    p.add_argument('--reference-max', type=temperature_option, default=None, metavar='K',
                   help='lap maximum of the mechanical reference (default: config, 407 K)')
    p.add_argument('--switch', action='append', default=[], metavar='TIME:STRATEGY',
                   help='switch to STRATEGY at TIME s from the run start (repeatable; --strategy '
                        'is the first); the handover of the graph (docs/control.md)')
    p.add_argument('--csv', metavar='FILE', help='write the last lap time series (with --switch: '
                                                 'every step of the run and each PID term)')
    p.add_argument('--plot', metavar='PNG', help='plot the last lap against the reference')
    p.add_argument('--switch-plot', metavar='PNG',
                   help='with --switch: P, I, D, FF of the incoming controller over the first '
                        'second of each switch')
    detailed.add_plant_options(p)
    p.set_defaults(func=simulate)

    t = sub.add_parser('tune', help='linearise at an operating point; Kessler PID gains',
                       description='tau_e and k_se at the steady state of a flow (paper formula '
                                   'and exact linearisation of the full model) and Kessler '
                                   'gains.')
    t.add_argument('--flow', type=float, required=True, metavar='KG_S', help='operating flow m_0')
    t.add_argument('--tau-c', type=float, default=10.0, metavar='S',
                   help='closed-loop time constant (default 10 s)')
    t.add_argument('--speed', type=float, default=None, metavar='RPM',
                   help='full-load engine speed of the point (default: lap mean at full load)')
    t.add_argument('--paper-point', action='store_true',
                   help="linearise at the paper's operating point (T_w0 373 K, T_cyl0 419 K) "
                        "instead of the model's steady state of --flow")
    t.add_argument('--config', default=None, metavar='FILE', help='model params-file')
    t.add_argument('--lap', default=None, metavar='FILE', help='lap CSV for the default speed')
    t.add_argument('--json', action='store_true', help='print JSON')
    t.set_defaults(func=tune)


def _schedule(args, sim):
    from thermal_mgmt.control.schedule import SwitchSchedule, parse_switch
    from thermal_mgmt.model.simulate import STRATEGIES
    if not args.switch:
        return None
    if args.match_max is not None:
        raise UserError('--switch and --match-max: choose one (the target search runs one law)')
    switches = [parse_switch(text, STRATEGIES) for text in args.switch]
    return SwitchSchedule(args.strategy, switches, sim.dt_s, steps=sim.speed_rpm.size)


@dataclass
class Case:
    """A `simulate` case on any plant: its run, the mechanical reference, what they ran at."""

    result: object              # the scored lap: a `Simulator` Result or a `PlantRun`
    reference: object           # the mechanical reference's scored lap
    reference_ratio: float      # kg/s per rpm: its lap maximum is --reference-max
    ratio: float                # the mechanical case's ratio (--match-max) or the reference's
    target_k: float
    target_coasting_k: float


def run_case(args, study):
    """Simulate the requested case and its mechanical reference on `study`'s plant: a Case."""
    schedule = _schedule(args, study)
    control = study.config.control
    reference_ratio = study.mechanical_ratio(args.reference_max
                                             or control.reference_max_temperature_k)
    reference = study.run('mechanical', ratio=reference_ratio)
    target = args.target if args.target is not None else control.target_k
    offset = (args.target_coasting if args.target_coasting is not None else target) - target
    ratio = reference_ratio
    if schedule is not None:
        result = study.run_switched(schedule, target_k=target, target_coasting_k=target + offset,
                                    ratio=ratio)
    elif args.strategy == 'mechanical':
        if args.match_max is not None:
            ratio = study.mechanical_ratio(args.match_max, option='--match-max')
        result = reference if ratio == reference_ratio else study.run('mechanical', ratio=ratio)
    else:
        if args.match_max is not None:
            target = study.target_for_max(args.strategy, args.match_max, offset_coasting_k=offset)
        result = study.run(args.strategy, target_k=target, target_coasting_k=target + offset)
    return Case(result, reference, reference_ratio, ratio, target, target + offset)


def warn_boiling(metrics, config, where=''):
    """One stderr line when the water crossed saturation (the models have no boiling)."""
    from thermal_mgmt.model.metrics import BOILING_KEY
    margin = metrics.get(BOILING_KEY)
    if margin is not None and margin < 0:
        print(f'thermal-mgmt: warning: {where}the water exceeds its saturation temperature at '
              f'{config.engine.coolant_pressure_pa / 1e5:g} bar by {-margin:.1f} K '
              '(subcooled boiling; neither model has boiling, so results there are not '
              'physical)', file=sys.stderr)


def _write_csv(path, study, case, stepped):
    result = case.result
    if getattr(result, 'run_series', None) is not None:   # --switch: every step, each term
        series = result.run_series
        columns = ('time_s', 'active') + tuple(c for c in CSV_COLUMNS if c != 'time_s') + tuple(
            k for k in series if k.startswith(('pid_', 'ff_pid_')))
    elif stepped:
        detailed.write_csv(path, study, result)   # the lumped columns, then every position's
        return
    else:
        series, columns = dict(result.series, time_s=result.time_s), CSV_COLUMNS
    with atomic_output(path) as tmp:
        np.savetxt(tmp, np.column_stack([series[c] for c in columns]), delimiter=',',
                   header=','.join(columns), comments='', fmt='%.10g')


def _plot(path, args, study, case, stepped):
    from thermal_mgmt.plots.lap import plot_lap_series
    run, reference = case.result, case.reference
    title = (args.strategy if args.strategy == 'mechanical'
             else f'{args.strategy}, target {case.target_k:.1f} K')
    if stepped:
        title = (f'{study.plant.kind} plant, {title} (command position '
                 f'{study.plant.command_position})')
    with atomic_output(path) as tmp:
        plot_lap_series(tmp, run.time_s,
                        detailed.plot_series(study, run) if stepped else run.series,
                        reference=reference.series, title=title,
                        reference_label='mechanical, max '
                                        f'{reference.metrics["max_temperature_k"]:.0f} K')


def simulate(args):
    """Run `simulate` on any plant."""
    from thermal_mgmt.model.metrics import PERIODIC_TOLERANCE_K
    if args.switch_plot and not args.switch:
        raise UserError('--switch-plot needs at least one --switch')
    stepped = detailed.wants_detailed(args)
    if stepped and args.switch:
        raise UserError('--switch: lumped plant only (the handover runs on the compiled kernel)')
    study = detailed.study_of(args)
    case = run_case(args, study)
    result, reference = case.result, case.reference
    saving_kw, share = heat_saving(result.metrics, reference.metrics)
    metrics = dict(result.metrics, heat_saving_kw=saving_kw)
    warn_boiling(metrics, study.config)
    if args.csv:
        _write_csv(args.csv, study, case, stepped)
    if args.switch_plot:
        from thermal_mgmt.plots.studies import plot_switch_terms
        plot_switch_terms(result.run_series, _schedule(args, study).changes, args.switch_plot)
    if args.plot:
        _plot(args.plot, args, study, case, stepped)
    laps = getattr(result, 'laps', None) or study.laps   # the lumped run may need more laps
    change = result.lap_change_k
    payload = {
        'strategy': args.strategy, 'plant': args.plant, 'target_k': case.target_k,
        'target_coasting_k': case.target_coasting_k, 'laps': laps, 'dt_s': study.dt_s,
        'anti_windup': study.config.control.pid.anti_windup, 'lap': study.lap.source,
        'metrics': metrics, 'heat_saving_share': share,
        'periodic': change is not None and change <= PERIODIC_TOLERANCE_K, 'lap_change_k': change,
        'reference': {'strategy': 'mechanical', 'ratio_kg_s_rpm': case.reference_ratio,
                      **({'calibration_laps': study.calibration_laps} if stepped else {}),
                      'metrics': reference.metrics},
    }
    if args.strategy == 'mechanical':
        payload['ratio_kg_s_rpm'] = case.ratio
    if args.switch:
        payload['switches'] = [{'time_s': step * study.dt_s, 'step': step, 'strategy': name}
                               for step, name in _schedule(args, study).changes]
    if stepped:
        payload.update(detailed.simulate_facts(study, result, reference))
    if args.json:
        print_json(payload)
        return 0
    on = (detailed.describe(study) if stepped
          else f'{study.lap.source} ({study.lap.duration_s:.1f} s)')
    print(f'{args.strategy} on {on}, metrics of lap {laps} of {laps}, dt {study.dt_s} s')
    if args.strategy != 'mechanical':
        target_text = f'{case.target_k:.2f} K'
        if case.target_coasting_k != case.target_k:
            target_text += f' (coasting {case.target_coasting_k:.2f} K)'
        print(f'target {target_text}')
    print(format_metrics(metrics, [('heat_saving_share', share)]))
    if change is None:
        print('periodic: not checked (one lap: nothing to compare; use --laps >= 2)')
    else:
        print(f'periodic: {"yes" if payload["periodic"] else "NO"} (temperature metrics changed '
              f'by {change:.3g} K from lap {laps - 1} to lap {laps})')
    if stepped:
        detailed.print_tables(payload)
    where = f' at {study.plant.command_position}' if stepped else ''
    print(f'reference: mechanical pump {case.reference_ratio * 1000:.4f} kg/s per 1000 rpm, '
          f'max {reference.metrics["max_temperature_k"]:.1f} K{where}, '
          f'{reference.metrics["mean_heat_flow_kw"]:.2f} kW to the water')
    return 0


def tune(args):
    """Run `tune`."""
    config = load_config(args.config or default_config_path())
    pump = config.pump
    if not pump.min_flow_kg_s <= args.flow <= pump.max_flow_kg_s:
        raise UserError(f'--flow {args.flow}: must be within the pump limits '
                        f'{pump.min_flow_kg_s}..{pump.max_flow_kg_s} kg/s')
    if not args.tau_c > 0:
        raise UserError(f'--tau-c {args.tau_c}: must be > 0 s')
    speed = args.speed
    if speed is None:
        lap = load_lap(args.lap or default_lap_path())
        speed_steps, full = lap.steps(config.control.period_s)
        speed = float(speed_steps[full].mean())
    if not speed > 0:
        raise UserError(f'--speed {speed}: must be > 0 rpm')
    lin = linearise(config, args.flow, speed)
    tau_p = pump.time_constant_s
    if args.paper_point:
        from dataclasses import replace

        from thermal_mgmt.model import linear
        tau_e, k_se = linear.paper_point(config, args.flow)
        lin = replace(lin, temperature_k=linear.PAPER_TEMPERATURE_K,
                      water_temperature_k=linear.PAPER_WATER_TEMPERATURE_K, paper_tau_e_s=tau_e,
                      paper_k_se_k_s_kg=k_se)
    paper = kessler_gains(lin.paper_tau_e_s, lin.paper_k_se_k_s_kg, tau_p, args.tau_c)
    exact = kessler_gains(lin.exact_tau_e_s, lin.exact_k_se_k_s_kg, tau_p, args.tau_c)
    pid = config.control.pid
    implied = controller_time_constants(pid.kp_kg_k_s, pid.ki_kg_k_s2, pid.kd_kg_k)
    payload = {
        'operating_point': {'flow_kg_s': lin.flow_kg_s, 'speed_rpm': lin.speed_rpm,
                            'temperature_k': lin.temperature_k,
                            'water_temperature_k': lin.water_temperature_k},
        'tau_c_s': args.tau_c, 'tau_p_s': tau_p,
        'paper': {'tau_e_s': lin.paper_tau_e_s, 'k_se_k_s_kg': lin.paper_k_se_k_s_kg,
                  'kp_kg_k_s': paper[0], 'ki_kg_k_s2': paper[1], 'kd_kg_k': paper[2]},
        'exact': {'tau_e_s': lin.exact_tau_e_s, 'k_se_k_s_kg': lin.exact_k_se_k_s_kg,
                  'kp_kg_k_s': exact[0], 'ki_kg_k_s2': exact[1], 'kd_kg_k': exact[2]},
        'ratio_exact_to_paper': {'tau_e': lin.exact_tau_e_s / lin.paper_tau_e_s,
                                 'k_se': lin.exact_k_se_k_s_kg / lin.paper_k_se_k_s_kg},
        'point': 'paper' if args.paper_point else 'model',
        # The configured gains (the paper's) as time constants of G_c = kI (1+T1 s)(1+T2 s)/s:
        # Kessler's rule compensates tau_e and tau_p, so it would give T_R2 = tau_p.
        'configured_gains': {'kp_kg_k_s': pid.kp_kg_k_s, 'ki_kg_k_s2': pid.ki_kg_k_s2,
                             'kd_kg_k': pid.kd_kg_k,
                             't_r1_s': implied[0] if implied else None,
                             't_r2_s': implied[1] if implied else None},
    }
    if args.json:
        print_json(payload)
        return 0
    where = ("the paper's point" if args.paper_point else 'steady')
    print(f'operating point: flow {lin.flow_kg_s:.3g} kg/s, full load {lin.speed_rpm:.0f} rpm, '
          f'{where} T_cyl {lin.temperature_k:.1f} K, T_w {lin.water_temperature_k:.1f} K'
          + (' (paper column; exact column at the steady state)' if args.paper_point else ''))
    print(f'{"":22}{"paper":>12}{"exact":>12}{"exact/paper":>13}')
    rows = [('tau_e [s]', lin.paper_tau_e_s, lin.exact_tau_e_s),
            ('k_se [K s/kg]', lin.paper_k_se_k_s_kg, lin.exact_k_se_k_s_kg),
            ('kP [kg/(K s)]', paper[0], exact[0]), ('kI [kg/(K s^2)]', paper[1], exact[1]),
            ('kD [kg/K]', paper[2], exact[2])]
    for name, a, b in rows:
        print(f'{name:<22}{a:>12.4g}{b:>12.4g}{b / a:>13.3f}')
    print(f'Kessler rule with tau_p = {tau_p} s, tau_c = {args.tau_c} s. The paper drops the '
          'combustion-side conductance from tau_e and the water heating from k_se.')
    if implied:
        print(f'configured gains kP {pid.kp_kg_k_s:g}, kI {pid.ki_kg_k_s2:g}, kD {pid.kd_kg_k:g} '
              f'imply T_R1 = {implied[0]:.1f} s, T_R2 = {implied[1]:.2f} s: not the Kessler gains '
              f'of the rule (T_R2 = tau_p = {tau_p} s, T_R1 = tau_e)')
    return 0
