"""Offline lap simulation: strategies over N laps, metrics of the last (periodic steady state).

The first N-1 laps are warm-up: the lumped head forgets its initial state within a few time
constants (2-20 s), so two warm-up laps of ~110 s leave the scored lap periodic. A PID without
anti-windup has no periodic state when its target is infeasible: its integral keeps winding up,
exactly as in the paper's runs.
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from thermal_mgmt.errors import UserError
from thermal_mgmt.model import kernel, params
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import steps_per_lap
from thermal_mgmt.model.metrics import lap_metrics
from thermal_mgmt.model.pid import anti_windup_code

STRATEGIES = tuple(kernel.STRATEGIES)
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
        if not self.dt_s > 0 or self.dt_s > 1.0:
            raise UserError(f'--dt {self.dt_s}: the step must be in (0, 1] s')
        if self.laps < 1:
            raise UserError(f'--laps {self.laps}: at least 1 lap')
        self.steps_per_lap = steps_per_lap(lap, self.dt_s)
        self.speed_rpm, self.full_load = lap.steps(self.dt_s, self.laps)
        self.alpha_c, self.act = CombustionModel(config.combustion).at(self.speed_rpm, self.full_load)
        self._eng = engine_vector(config.engine)
        self._pmp = pump_vector(config.pump)
        hyd = config.hydraulics
        self._hyd = np.array([hyd.reference_pressure_drop_pa, hyd.reference_flow_kg_s,
                              hyd.water_density_kg_m3])
        self._state0 = np.array([config.engine.initial_temperature_k, config.initial_flow_kg_s])
        self._record_from = (self.laps - 1) * self.steps_per_lap

    def _targets(self, target_k, target_coasting_k):
        target_k = self.config.control.target_k if target_k is None else float(target_k)
        target_coasting_k = target_k if target_coasting_k is None else float(target_coasting_k)
        for name, value in (('target', target_k), ('target-coasting', target_coasting_k)):
            params.check_temperature_k(value, f'--{name}')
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

    def run(self, strategy, target_k=None, target_coasting_k=None, pid_params=None, ratio=None):
        """Simulate one strategy; the Result holds the last lap."""
        target_k, target_coasting_k, targets, ff, ratio = self._inputs(
            strategy, target_k, target_coasting_k, ratio)
        gains = gains_vector(pid_params or self.config.control.pid)
        out = kernel.run_series(kernel.STRATEGIES[strategy], self._state0, self.speed_rpm,
                                self.alpha_c, self.act, targets, ff, self.dt_s, ratio, gains,
                                self._eng, self._pmp, self._record_from)
        series = dict(zip(SERIES_KEYS, out))
        scored = slice(self._record_from, None)
        series['speed_rpm'] = self.speed_rpm[scored]
        series['full_load'] = self.full_load[scored]
        series['target_k'] = targets[scored]
        series['nominal_flow_kg_s'] = ff[scored]
        metrics = lap_metrics(series['temperature_k'], series['flow_kg_s'], series['heat_flow_w'],
                              self.lap.duration_s, self.config.hydraulics)
        time_s = np.arange(self.steps_per_lap) * self.dt_s
        return Result(time_s, series, metrics, target_k, target_coasting_k, ratio)

    def run_sets(self, strategy, gain_sets, target_k=None, target_coasting_k=None):
        """Metrics array (sets x kernel.N_METRICS) for many PID gain sets, in parallel."""
        _, _, targets, ff, ratio = self._inputs(strategy, target_k, target_coasting_k, 0.0)
        return kernel.run_sets(kernel.STRATEGIES[strategy], self._state0, self.speed_rpm,
                               self.alpha_c, self.act, targets, ff, self.dt_s, ratio,
                               np.ascontiguousarray(gain_sets, dtype=float), self._eng, self._pmp,
                               self._hyd, self._record_from)

    def _max_temperature(self, strategy, **kwargs):
        return self.run(strategy, **kwargs).metrics['max_temperature_k']

    def mechanical_ratio(self, max_temperature_k):
        """The speed-to-flow ratio (kg/s per rpm) whose lap maximum equals max_temperature_k."""
        pump = self.config.pump
        low = pump.min_flow_kg_s / self.speed_rpm.max()
        high = pump.max_flow_kg_s / self.speed_rpm.min()

        def excess(ratio):
            return self._max_temperature('mechanical', ratio=ratio) - max_temperature_k
        if excess(low) < 0 or excess(high) > 0:
            raise UserError(f'--reference-max {max_temperature_k} K: the mechanical pump cannot reach it '
                            f'within the flow limits {pump.min_flow_kg_s}..{pump.max_flow_kg_s} kg/s')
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
        return brentq(excess, low, high, xtol=1e-6)
