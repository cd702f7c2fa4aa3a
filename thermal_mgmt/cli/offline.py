"""`simulate` and `tune`: one strategy over a lap, and the linear design point."""
import sys

import numpy as np

from thermal_mgmt.atomic import atomic_output
from thermal_mgmt.cli import detailed
from thermal_mgmt.cli.common import add_model_options, make_simulator, temperature_option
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


def run_case(args):
    """Simulate the requested case and its mechanical reference; (result, reference, sim)."""
    sim = make_simulator(args)
    schedule = _schedule(args, sim)
    control = sim.config.control
    reference_max = args.reference_max or control.reference_max_temperature_k
    reference = sim.run('mechanical', ratio=sim.mechanical_ratio(reference_max))
    target = args.target if args.target is not None else control.target_k
    offset = (args.target_coasting if args.target_coasting is not None else target) - target
    if schedule is not None:
        return sim.run_switched(schedule, target_k=target, target_coasting_k=target + offset,
                                ratio=reference.ratio_kg_s_rpm), reference, sim
    if args.strategy == 'mechanical':
        ratio = (reference.ratio_kg_s_rpm if args.match_max is None
                 else sim.mechanical_ratio(args.match_max))
        return sim.run('mechanical', ratio=ratio), reference, sim
    if args.match_max is not None:
        target = sim.target_for_max(args.strategy, args.match_max, offset_coasting_k=offset)
    coasting = target + offset
    return sim.run(args.strategy, target_k=target, target_coasting_k=coasting), reference, sim


def warn_boiling(metrics, config, where=''):
    """One stderr line when the water crossed saturation (the models have no boiling)."""
    from thermal_mgmt.model.metrics import BOILING_KEY
    margin = metrics.get(BOILING_KEY)
    if margin is not None and margin < 0:
        print(f'thermal-mgmt: warning: {where}the water exceeds its saturation temperature at '
              f'{config.engine.coolant_pressure_pa / 1e5:g} bar by {-margin:.1f} K '
              '(subcooled boiling; neither model has boiling, so results there are not '
              'physical)', file=sys.stderr)


def simulate(args):
    """Run `simulate`."""
    if args.switch_plot and not args.switch:
        raise UserError('--switch-plot needs at least one --switch')
    if detailed.wants_detailed(args):
        return detailed.simulate(args)
    result, reference, sim = run_case(args)
    saving_kw, share = heat_saving(result.metrics, reference.metrics)
    metrics = dict(result.metrics, heat_saving_kw=saving_kw)
    warn_boiling(metrics, sim.config)
    if args.csv:
        if result.run_series is not None:
            series = result.run_series
            columns = ('time_s', 'active') + tuple(
                c for c in CSV_COLUMNS if c != 'time_s') + tuple(
                k for k in series if k.startswith(('pid_', 'ff_pid_')))
        else:
            series, columns = dict(result.series, time_s=result.time_s), CSV_COLUMNS
        with atomic_output(args.csv) as tmp:
            np.savetxt(tmp, np.column_stack([series[c] for c in columns]), delimiter=',',
                       header=','.join(columns), comments='', fmt='%.10g')
    if args.switch_plot:
        from thermal_mgmt.plots.studies import plot_switch_terms
        schedule = _schedule(args, sim)
        plot_switch_terms(result.run_series, schedule.changes, args.switch_plot)
    if args.plot:
        from thermal_mgmt.plots.lap import plot_lap_series
        with atomic_output(args.plot) as tmp:
            plot_lap_series(tmp, result.time_s, result.series, reference=reference.series,
                            title=f'{args.strategy}, target {result.target_k:.1f} K',
                            reference_label='mechanical, max '
                                            f'{reference.metrics["max_temperature_k"]:.0f} K')
    payload = {
        'strategy': args.strategy, 'target_k': result.target_k,
        'target_coasting_k': result.target_coasting_k, 'laps': result.laps, 'dt_s': sim.dt_s,
        'anti_windup': sim.config.control.pid.anti_windup, 'lap': sim.lap.source,
        'metrics': metrics, 'heat_saving_share': share,
        'periodic': result.periodic, 'lap_change_k': result.lap_change_k,
        'reference': {'strategy': 'mechanical', 'ratio_kg_s_rpm': reference.ratio_kg_s_rpm,
                      'metrics': reference.metrics},
    }
    if args.strategy == 'mechanical':
        payload['ratio_kg_s_rpm'] = result.ratio_kg_s_rpm
    if args.switch:
        payload['switches'] = [{'time_s': step * sim.dt_s, 'step': step, 'strategy': name}
                               for step, name in _schedule(args, sim).changes]
    if args.json:
        print_json(payload)
        return 0
    print(f'{args.strategy} on {sim.lap.source} ({sim.lap.duration_s:.1f} s), '
          f'metrics of lap {result.laps} of {result.laps}, dt {sim.dt_s} s')
    if args.strategy != 'mechanical':
        target_text = f'{result.target_k:.2f} K'
        if result.target_coasting_k != result.target_k:
            target_text += f' (coasting {result.target_coasting_k:.2f} K)'
        print(f'target {target_text}')
    print(format_metrics(metrics, [('heat_saving_share', share)]))
    if result.lap_change_k is None:
        print('periodic: not checked (one lap: nothing to compare; use --laps >= 2)')
    else:
        print(f'periodic: {"yes" if result.periodic else "NO"} (temperature metrics changed by '
              f'{result.lap_change_k:.3g} K from lap {result.laps - 1} to lap {result.laps})')
    print(f'reference: mechanical pump {reference.ratio_kg_s_rpm * 1000:.4f} kg/s per 1000 rpm, '
          f'max {reference.metrics["max_temperature_k"]:.1f} K, '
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
