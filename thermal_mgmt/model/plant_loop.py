"""Offline closed loop on any `model.plant.Plant`: the lumped kernel's strategies, plant-agnostic.

Strategies are stepped through the plant interface with the control laws' one home (`pid.Pid`,
the `physics` pump and laws).

The order of a step is the ring's (model/kernel.py): T_k -> command u_k -> pump m_{k+1} ->
plant.step(m_{k+1}, op_k). The feed-forward law is the lumped one, whatever the plant.
"""

from dataclasses import dataclass

import numpy as np

from thermal_mgmt.control import strategies
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import steps_per_lap
from thermal_mgmt.model.metrics import lap_change_k, lap_metrics
from thermal_mgmt.model.pid import Pid, start_bias

STRATEGIES = strategies.CONTROLLERS
PROGRESS_STEPS = 500   # a run's progress callback: every this many steps (5 s of a lap at 10 ms)


@dataclass
class PlantRun:
    """The scored lap of a run: command-position series and metrics, every position, regions."""

    time_s: np.ndarray
    series: dict
    metrics: dict
    positions: dict
    position_series_k: np.ndarray
    region_heat_flow_w: np.ndarray
    boiling: dict = None  # the plant's saturation report of the scored lap (`boiling.report`)
    lap_change_k: float = None   # from the lap before the scored one (None with one lap)


def position_metrics(names, series_k):
    """{name: {mean, std, min, max temperature K}} of a (positions x samples) array."""
    return {
        name: {
            'mean_temperature_k': float(row.mean()),
            'std_temperature_k': float(row.std()),
            'min_temperature_k': float(row.min()),
            'max_temperature_k': float(row.max()),
        }
        for name, row in zip(names, series_k)
    }


class PlantLoop:
    """A lap prepared for closed-loop runs of one plant at one dt."""

    def __init__(self, config, lap, plant, dt_s=None):
        self.config, self.lap, self.plant = config, lap, plant
        self.dt_s = float(dt_s if dt_s is not None else config.control.period_s)
        if not 0 < self.dt_s <= 1.0:
            raise UserError(f'--dt {self.dt_s}: the step must be in (0, 1] s')
        self.steps_per_lap = steps_per_lap(lap, self.dt_s)
        self.speed_rpm, self.full_load = lap.steps(self.dt_s)
        self.alpha_c, self.act = CombustionModel(config.combustion).at(
            self.speed_rpm, self.full_load
        )

    def feedforward(self, targets):
        """The lumped feed-forward flow at every step of the lap."""
        e, p = self.config.engine, self.config.pump
        return np.array(
            [
                physics.feedforward_flow(
                    a,
                    t_mod,
                    target,
                    e.area_ratio_chi,
                    e.reference_htc_w_m2_k,
                    e.reference_flow_kg_s,
                    e.reynolds_exponent,
                    e.inlet_water_temperature_k,
                    p.min_flow_kg_s,
                    p.max_flow_kg_s,
                )
                for a, t_mod, target in zip(self.alpha_c, self.act, targets)
            ]
        )

    def mechanical_flows(self, ratio):
        """The pump's flow m_{k+1} at every step k of the periodic lap of the mechanical pump.

        Its command (ratio x speed) does not depend on the temperature, so its lap is known
        before the run: the pump's lag run round the lap until it closes on itself (the lag
        forgets its start within a few time constants; two laps).
        """
        pump = self.config.pump
        decay = physics.pump_decay(self.dt_s, pump.time_constant_s)
        flows = np.empty(self.steps_per_lap)
        flow = ratio * float(self.speed_rpm[-1])
        for _ in range(2):
            for k, speed in enumerate(self.speed_rpm):
                flow = physics.pump_advance(flow, ratio * float(speed), decay,
                                            pump.min_flow_kg_s, pump.max_flow_kg_s)
                flows[k] = flow
        return flows

    def run(
        self,
        strategy,
        target_k=None,
        target_coasting_k=None,
        ratio=None,
        pid_params=None,
        laps=1,
        flow_kg_s=None,
        state=None,
        progress=None,
    ):
        """Run `laps` laps from the plant's current state (or `state`); score the last.

        `flow_kg_s` is the pump's flow at the start (default: the config's initial flow);
        `progress(steps)` is called every PROGRESS_STEPS steps. Returns a PlantRun; the plant is
        left at the end of the run.
        """
        law = strategies.get(strategy, STRATEGIES)
        if strategy == 'mechanical' and ratio is None:
            raise UserError('the mechanical strategy needs its ratio (kg/s per rpm)')
        control, pump = self.config.control, self.config.pump
        target_k = control.target_k if target_k is None else float(target_k)
        target_coasting_k = target_k if target_coasting_k is None else float(target_coasting_k)
        targets = np.where(self.full_load, target_k, target_coasting_k)
        ff = (
            self.feedforward(targets)
            if law.uses_feedforward
            else np.zeros(self.steps_per_lap)
        )
        if state is not None:
            self.plant.set_state(state)
        plant = self.plant
        flow = self.config.initial_flow_kg_s if flow_kg_s is None else float(flow_kg_s)
        decay = physics.pump_decay(self.dt_s, pump.time_constant_s)
        pid = None
        if law.uses_pid:
            pid = Pid(pid_params or control.pid, pump.min_flow_kg_s, pump.max_flow_kg_s)
            pid.start(start_bias(law.uses_feedforward, flow))   # the documented start of a run
        n = self.steps_per_lap
        before = np.empty(n)   # the command position over the lap before the scored one
        out = np.empty((5, n))
        positions = np.empty((len(plant.position_names), n))
        regions = np.empty((len(plant.region_names), n))
        monitor = getattr(plant, 'boiling', None)
        for lap_index in range(laps):
            scored = lap_index == laps - 1
            if scored and monitor is not None:
                monitor.reset()
            current_positions = plant.position_temperatures_k()
            for k in range(n):
                current = plant.temperature_k
                if strategy == 'mechanical':
                    command = ratio * self.speed_rpm[k]
                elif strategy == 'feedforward':
                    command = ff[k]
                else:
                    command = pid.update(
                        targets[k], current, self.dt_s, ff[k]
                    )
                flow = physics.pump_advance(
                    flow, command, decay, pump.min_flow_kg_s, pump.max_flow_kg_s
                )
                result = plant.step(flow, self.speed_rpm[k], bool(self.full_load[k]), self.dt_s)
                if lap_index == laps - 2:
                    before[k] = current
                if scored:
                    out[:, k] = (
                        current,
                        result.water_temperature_k,
                        result.heat_flow_w,
                        flow,
                        command,
                    )
                    positions[:, k] = current_positions
                    regions[:, k] = result.region_heat_flow_w
                current_positions = result.position_temperatures_k
                if progress is not None and (k + 1) % PROGRESS_STEPS == 0:
                    progress(PROGRESS_STEPS)
            if progress is not None and n % PROGRESS_STEPS:
                progress(n % PROGRESS_STEPS)
        keys = ('temperature_k', 'water_temperature_k', 'heat_flow_w', 'flow_kg_s', 'command_kg_s')
        series = dict(zip(keys, out))
        series.update(
            speed_rpm=self.speed_rpm,
            full_load=self.full_load,
            target_k=targets,
            nominal_flow_kg_s=ff,
        )
        metrics = lap_metrics(
            series['temperature_k'],
            series['flow_kg_s'],
            series['heat_flow_w'],
            self.lap.duration_s,
            self.config.hydraulics,
        )
        change = None
        if laps >= 2:
            previous = position_metrics(('before',), before[None])['before']
            change = lap_change_k(metrics, previous)
        return PlantRun(
            np.arange(n) * self.dt_s,
            series,
            metrics,
            position_metrics(plant.position_names, positions),
            positions,
            regions,
            None if monitor is None else monitor.report(),
            change,
        )

    def region_heat_kw(self, run):
        """{region: lap-mean gas-side heat flow kW} of a run."""
        return {
            name: float(row.mean()) / 1e3
            for name, row in zip(self.plant.region_names, run.region_heat_flow_w)
        }
