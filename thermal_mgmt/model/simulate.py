"""Offline lap simulation: strategies over N laps, metrics of the last (periodic steady state).

The start (docs/control.md): the head at `engine.initial_temperature_k`, the pump at m_0, a PID's
integral at its bias (`pid.start_bias`, independent of the initial temperature). The first N-1
laps are warm-up: the head forgets its start within a few time constants (2-20 s), the integral
within a few closed-loop integral times. Whether the scored lap is periodic is measured, not
assumed: `lap_change_k` is the largest change of the temperature metrics (mean, std, min, max)
from lap N-1 to lap N and `periodic` is lap_change_k <= PERIODIC_TOLERANCE_K (false with a single
lap: nothing to compare). Without an explicit number of laps (`laps=None`: the config's
`simulation.laps`), a run that is not periodic is re-run with twice the laps, up to
`simulation.max_laps`; an explicit number of laps (as a graph run has) is run as given. A PID
without anti-windup has no periodic state when its target is
infeasible (its integral keeps winding up, as in the paper's runs), and neither has an
integral-only controller near the Monte Carlo box edge kP = 0 (a limit cycle).

Switch schedules (`run_switched`: `control.schedule`, the handover of `model.switching`) run in
Python with the nodes' `Pid` objects and the same physics functions as the compiled kernel, so
the handover is the graph's.
"""
from dataclasses import dataclass

import numpy as np

from thermal_mgmt.control import strategies
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import kernel, physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import steps_per_lap
from thermal_mgmt.model.metrics import PERIODIC_TOLERANCE_K, lap_change_k, lap_metrics
from thermal_mgmt.model.pid import anti_windup_code
from thermal_mgmt.model.switching import PidCandidate
from thermal_mgmt.model.validation import check_targets

STRATEGIES = strategies.CONTROLLERS
SERIES_KEYS = ('temperature_k', 'water_temperature_k', 'heat_flow_w', 'flow_kg_s', 'command_kg_s')


@dataclass
class Result:
    """The scored (last) lap of a run: time series and metrics."""

    time_s: np.ndarray
    series: dict
    metrics: dict
    target_k: float
    target_coasting_k: float
    ratio_kg_s_rpm: float
    periodic: bool = False
    lap_change_k: float = None
    run_series: dict = None     # run_switched: every step of the run, terms per PID candidate
    laps: int = None            # laps run (more than asked when a longer run was needed)


def engine_vector(engine):
    """Engine parameters in the order the compiled plant step takes them."""
    return np.array(engine.plant_args())


def pump_vector(pump):
    """Pump parameters in the order the compiled pump step takes them."""
    return np.array([pump.time_constant_s, pump.min_flow_kg_s, pump.max_flow_kg_s])


def gains_vector(pid_params):
    """PID parameters in the order the compiled PID step takes them."""
    return np.array([pid_params.kp_kg_k_s, pid_params.ki_kg_k_s2, pid_params.kd_kg_k,
                     pid_params.derivative_filter_s, anti_windup_code(pid_params.anti_windup),
                     pid_params.tracking_time_s], dtype=float)


class Simulator:
    """A lap prepared for repeated runs at one dt and number of laps."""

    def __init__(self, config, lap, dt_s=None, laps=None):
        self.config, self.lap = config, lap
        self.dt_s = float(dt_s if dt_s is not None else config.control.period_s)
        self.laps = int(laps if laps is not None else config.laps)
        self.extend = laps is None      # re-run a non-periodic case with more warm-up laps
        self._longer = None
        if not self.dt_s > 0 or self.dt_s > 1.0:
            raise UserError(f'--dt {self.dt_s}: the step must be in (0, 1] s')
        if self.laps < 1:
            raise UserError(f'--laps {self.laps}: at least 1 lap')
        self.steps_per_lap = steps_per_lap(lap, self.dt_s)
        self.speed_rpm, self.full_load = lap.steps(self.dt_s, self.laps)
        self.alpha_c, self.act = CombustionModel(config.combustion).at(self.speed_rpm,
                                                                       self.full_load)
        self._eng = engine_vector(config.engine)
        self._pmp = pump_vector(config.pump)
        hyd = config.hydraulics
        self._hyd = np.array([hyd.reference_pressure_drop_pa, hyd.reference_flow_kg_s,
                              hyd.water_density_kg_m3])
        self._state0 = np.array([config.engine.initial_temperature_k, config.initial_flow_kg_s])
        self._record_from = (self.laps - 1) * self.steps_per_lap
        # run() records the previous lap too, for the lap-to-lap change
        self._series_from = max(self.laps - 2, 0) * self.steps_per_lap

    def check_targets(self, target_k=None, target_coasting_k=None):
        """(target, coasting target) K of a run, the config's where not given.

        UserError out of range: a study checks before it runs long.
        """
        return check_targets(target_k, target_coasting_k, self.config.control.target_k)

    def _targets(self, target_k, target_coasting_k):
        target_k, target_coasting_k = self.check_targets(target_k, target_coasting_k)
        targets = np.where(self.full_load, target_k, target_coasting_k)
        return target_k, target_coasting_k, targets

    def _inputs(self, strategy, target_k, target_coasting_k, ratio):
        if strategy not in kernel.STRATEGIES:
            raise UserError(f'unknown strategy "{strategy}" (allowed: {", ".join(STRATEGIES)})')
        target_k, target_coasting_k, targets = self._targets(target_k, target_coasting_k)
        ff = kernel.feedforward_series(self.alpha_c, self.act, targets, self._eng, self._pmp)
        if strategy == 'mechanical' and ratio is None:
            ratio = self.mechanical_ratio(self.config.control.reference_max_temperature_k)
        return target_k, target_coasting_k, targets, ff, float(ratio or 0.0)

    def longer(self):
        """The same case with twice the laps (at most `simulation.max_laps`), or None."""
        if not self.extend or self.laps >= self.config.max_laps:
            return None
        if self._longer is None:
            self._longer = Simulator(self.config, self.lap, self.dt_s,
                                     min(2 * self.laps, self.config.max_laps))
            self._longer.extend = True
        return self._longer

    def run(self, strategy, target_k=None, target_coasting_k=None, pid_params=None, ratio=None):
        """Simulate one strategy; the Result holds the last lap.

        That is the last lap of a longer run when the first was not periodic (module docstring).
        """
        result = self._run(strategy, target_k, target_coasting_k, pid_params, ratio)
        longer = self.longer()
        if result.periodic or result.lap_change_k is None or longer is None:
            return result
        return longer.run(strategy, target_k, target_coasting_k, pid_params, ratio)

    def _run(self, strategy, target_k, target_coasting_k, pid_params, ratio):
        target_k, target_coasting_k, targets, ff, ratio = self._inputs(
            strategy, target_k, target_coasting_k, ratio)
        gains = gains_vector(pid_params or self.config.control.pid)
        out = kernel.run_series(kernel.STRATEGIES[strategy], self._state0, self.speed_rpm,
                                self.alpha_c, self.act, targets, ff, self.dt_s, ratio, gains,
                                self._eng, self._pmp, self._series_from)
        return self._result(dict(zip(SERIES_KEYS, out)), self._series_from, targets, ff,
                            target_k, target_coasting_k, ratio)

    def _metrics(self, series, first, stop):
        return lap_metrics(series['temperature_k'][first:stop], series['flow_kg_s'][first:stop],
                           series['heat_flow_w'][first:stop], self.lap.duration_s,
                           self.config.hydraulics, series['water_temperature_k'][first:stop],
                           self.config.engine.coolant_pressure_pa)

    def _result(self, recorded, recorded_from, targets, ff, target_k, target_coasting_k, ratio,
                run_series=None):
        """The Result of the scored lap from series recorded from step `recorded_from` on."""
        scored = self._record_from - recorded_from
        series = {key: values[scored:] for key, values in recorded.items()}
        steps = slice(self._record_from, None)
        series['speed_rpm'] = self.speed_rpm[steps]
        series['full_load'] = self.full_load[steps]
        series['target_k'] = targets[steps]
        series['nominal_flow_kg_s'] = ff[steps]
        metrics = self._metrics(series, 0, None)
        periodic, change = False, None
        if scored >= self.steps_per_lap:
            previous = self._metrics(recorded, scored - self.steps_per_lap, scored)
            change = lap_change_k(metrics, previous)
            periodic = change <= PERIODIC_TOLERANCE_K
        time_s = np.arange(self.steps_per_lap) * self.dt_s
        return Result(time_s, series, metrics, target_k, target_coasting_k, ratio, periodic,
                      change, run_series, self.laps)

    def run_switched(self, schedule, target_k=None, target_coasting_k=None, pid_params=None,
                     ratio=None):
        """Simulate a switch schedule (`control.schedule.SwitchSchedule`) with the nodes' handover.

        The Result holds the last lap and, in `run_series`, every step of the run with the
        terms of each PID candidate.
        """
        for name in schedule.strategies:
            if name not in kernel.STRATEGIES:
                raise UserError(f'unknown strategy "{name}" (allowed: {", ".join(STRATEGIES)})')
        if 'mechanical' in schedule.strategies and ratio is None:
            ratio = self.mechanical_ratio(self.config.control.reference_max_temperature_k)
        target_k, target_coasting_k, targets, ff, _ = self._inputs(
            'pid', target_k, target_coasting_k, 0.0)
        ratio = float(ratio or 0.0)
        params = pid_params or self.config.control.pid
        pump, engine = self.config.pump, self.config.engine
        m0 = self.config.initial_flow_kg_s
        pids = {name: PidCandidate(params, pump.min_flow_kg_s, pump.max_flow_kg_s,
                                   strategies.BY_NAME[name].uses_feedforward, m0)
                for name in strategies.PID_STRATEGIES}
        n, dt = self.speed_rpm.size, self.dt_s
        keys = SERIES_KEYS + ('active',) + tuple(
            f'{name}_{term}_kg_s' for name in pids for term in ('p', 'i', 'd', 'ff', 'output'))
        out = {key: np.empty(n) for key in keys}
        decay = physics.pump_decay(dt, pump.time_constant_s)
        plant = engine.plant_args()
        codes = kernel.STRATEGIES
        temperature, flow, applied = self._state0[0], self._state0[1], m0
        for k in range(n):
            active = schedule.active(k)
            answers = {'mechanical': physics.mechanical_flow(self.speed_rpm[k], ratio),
                       'feedforward': ff[k]}
            for name, cand in pids.items():
                answers[name] = cand.step(active == name, applied, targets[k], temperature, dt,
                                          ff[k])
                p, i, d, f = cand.terms
                out[f'{name}_p_kg_s'][k], out[f'{name}_i_kg_s'][k] = p, i
                out[f'{name}_d_kg_s'][k], out[f'{name}_ff_kg_s'][k] = d, f
                out[f'{name}_output_kg_s'][k] = answers[name]
            applied = answers[active]
            flow = physics.pump_advance(flow, applied, decay, pump.min_flow_kg_s,
                                        pump.max_flow_kg_s)
            out['temperature_k'][k] = temperature
            temperature, water, heat = physics.plant_step(
                temperature, flow, self.alpha_c[k], self.act[k], dt, *plant)
            out['water_temperature_k'][k], out['heat_flow_w'][k] = water, heat
            out['flow_kg_s'][k], out['command_kg_s'][k] = flow, applied
            out['active'][k] = codes[active]
        recorded = {key: out[key] for key in SERIES_KEYS}
        run_series = dict(out, time_s=np.arange(n) * dt, target_k=targets,
                          full_load=self.full_load, nominal_flow_kg_s=ff,
                          speed_rpm=self.speed_rpm)
        return self._result(recorded, 0, targets, ff, target_k, target_coasting_k, ratio,
                            run_series)

    def run_sets(self, strategy, gain_sets, target_k=None, target_coasting_k=None):
        """Metrics array (sets x kernel.N_METRICS) for many PID gain sets, in parallel.

        The sets that are not periodic are re-run with more laps, as `run` does.
        """
        gain_sets = np.ascontiguousarray(np.atleast_2d(gain_sets), dtype=float)
        out = self._run_sets(strategy, gain_sets, target_k, target_coasting_k)
        longer = self.longer()
        redo = out[:, kernel.M_LAP_CHANGE] > PERIODIC_TOLERANCE_K
        if longer is not None and redo.any():
            out[redo] = longer.run_sets(strategy, gain_sets[redo], target_k, target_coasting_k)
        return out

    def _run_sets(self, strategy, gain_sets, target_k, target_coasting_k):
        _, _, targets, ff, ratio = self._inputs(strategy, target_k, target_coasting_k, 0.0)
        out = np.empty((gain_sets.shape[0], kernel.N_METRICS))
        for mode in np.unique(gain_sets[:, 4]):    # one anti-windup mode per compiled call
            rows = gain_sets[:, 4] == mode
            out[rows] = kernel.run_sets(
                kernel.STRATEGIES[strategy], self._state0, self.speed_rpm, self.alpha_c,
                self.act, targets, ff, self.dt_s, ratio, np.ascontiguousarray(gain_sets[rows]),
                self._eng, self._pmp, self._hyd, self._record_from, self.steps_per_lap)
        return out

    def _max_temperature(self, strategy, **kwargs):
        return self.run(strategy, **kwargs).metrics['max_temperature_k']

    def reference_ratio(self):
        """The mechanical ratio whose lap maximum is `control.reference_max_temperature_k`."""
        return self.mechanical_ratio(self.config.control.reference_max_temperature_k)

    def mechanical_ratio(self, max_temperature_k, option='--reference-max'):
        """The speed-to-flow ratio (kg/s per rpm) whose lap maximum equals max_temperature_k.

        A maximum the pump cannot reach is a UserError naming `option`.
        """
        pump = self.config.pump
        low = pump.min_flow_kg_s / self.speed_rpm.max()
        high = pump.max_flow_kg_s / self.speed_rpm.min()

        def excess(ratio):
            return self._max_temperature('mechanical', ratio=ratio) - max_temperature_k
        if excess(low) < 0 or excess(high) > 0:
            raise UserError(f'{option} {max_temperature_k} K: the mechanical pump cannot '
                            f'reach it within the flow limits {pump.min_flow_kg_s}..'
                            f'{pump.max_flow_kg_s} kg/s')
        from scipy.optimize import brentq  # here, not at import: scipy.optimize takes 0.5 s
        return brentq(excess, low, high, xtol=1e-12, rtol=1e-10)

    def target_for_max(self, strategy, max_temperature_k, offset_coasting_k=0.0, pid_params=None):
        """The target whose lap maximum equals max_temperature_k (coasting target offset kept)."""
        def excess(target):
            return self._max_temperature(strategy, target_k=target,
                                         target_coasting_k=target + offset_coasting_k,
                                         pid_params=pid_params) - max_temperature_k
        # Below T_wi + 5 K the feed-forward law has no positive base and falls back to the
        # minimum flow, so the bracket starts above it, where the maximum rises with the target.
        low = max(max_temperature_k - 60.0, self.config.engine.inlet_water_temperature_k + 5.0)
        high = max_temperature_k + 20.0
        if excess(low) > 0 or excess(high) < 0:
            raise UserError(f'--match-max {max_temperature_k} K: {strategy} cannot reach that '
                            f'maximum with a target in {low:.0f}..{high:.0f} K')
        from scipy.optimize import brentq
        return brentq(excess, low, high, xtol=1e-6)
