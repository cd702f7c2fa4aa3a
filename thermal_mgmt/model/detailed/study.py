"""Lap studies on the detailed plant: periodic starts, the mechanical reference, sweeps.

Every run starts from a periodic start (`DetailedPlant.steady_start`: the steady state of the
lap-mean boundary at the flow the strategy needs on average), runs `warmup_laps` laps and scores
the next one, so runs are independent of each other and of their order.
"""

import numpy as np
from scipy.optimize import brentq

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.detailed.loop import PlantLoop
from thermal_mgmt.model.metrics import heat_saving

MEAN_SAMPLE_S = 0.1  # step of the lap-mean boundary used for the periodic start


class DetailedStudy:
    """A detailed plant on a lap: runs from periodic starts and the mechanical reference."""

    def __init__(self, config, lap, plant, dt_s=None, warmup_laps=1):
        if warmup_laps < 0:
            raise UserError(f'--laps: at least 1 lap (got {warmup_laps + 1})')
        self.config, self.lap, self.plant = config, lap, plant
        self.loop = PlantLoop(config, lap, plant, dt_s)
        self.dt_s = self.loop.dt_s
        self.warmup_laps = warmup_laps
        self._mean_speed, self._mean_load = lap.steps(MEAN_SAMPLE_S)

    @property
    def laps(self):
        """Laps per run (warm-up + scored)."""
        return self.warmup_laps + 1

    def _start(self, flow_kg_s):
        self.plant.steady_start(flow_kg_s, self._mean_speed, self._mean_load)

    def start_for(self, target_k):
        """The constant flow whose periodic start holds the command position at the target.

        The plant is left at that periodic start (the last root-finding evaluation).
        """
        pump = self.config.pump

        def excess(flow):
            self._start(flow)
            return self.plant.temperature_k - target_k

        low, high = pump.min_flow_kg_s, pump.max_flow_kg_s
        if excess(low) <= 0:
            return low
        if excess(high) >= 0:
            return high
        return brentq(excess, low, high, xtol=1e-3)

    def run(self, strategy, target_k=None, target_coasting_k=None, ratio=None, pid_params=None):
        """One run from its periodic start; the PlantRun of the scored lap."""
        control = self.config.control
        target_k = control.target_k if target_k is None else float(target_k)
        if strategy == 'mechanical':
            if ratio is None:
                raise UserError('the mechanical strategy needs its ratio (kg/s per rpm)')
            pump = self.config.pump
            flow = float(
                np.clip(ratio * self._mean_speed, pump.min_flow_kg_s, pump.max_flow_kg_s).mean()
            )
            self._start(flow)
        else:
            flow = self.start_for(target_k)
        return self.loop.run(
            strategy,
            target_k=target_k,
            target_coasting_k=target_coasting_k,
            ratio=ratio,
            pid_params=pid_params,
            laps=self.laps,
            flow_kg_s=flow,
        )

    def mechanical_ratio(self, max_temperature_k, guess=None):
        """The speed-to-flow ratio whose lap maximum at the command position is the given K.

        With a `guess` (e.g. the lumped model's ratio) the root is bracketed around it first,
        which saves the evaluations (two laps each) of the full bracket.
        """
        pump = self.config.pump
        top = float(self.loop.speed_rpm.max())
        low, high = pump.min_flow_kg_s / top, pump.max_flow_kg_s / top

        def excess(ratio):
            run = self.run('mechanical', ratio=ratio)
            return run.metrics['max_temperature_k'] - max_temperature_k
        if guess is not None:
            a, b = max(low, 0.8 * guess), min(high, 1.6 * guess)
            if excess(a) > 0 > excess(b):
                return brentq(excess, a, b, xtol=1e-12, rtol=1e-4)
        at_high = excess(high)
        if at_high > 0:
            raise UserError(
                f'--reference-max {max_temperature_k} K: the mechanical pump cannot '
                f"keep the detailed plant's {self.plant.command_position} that cool "
                f'within {pump.max_flow_kg_s} kg/s '
                f'(lap maximum {at_high + max_temperature_k:.1f} K)'
            )
        if excess(low) < 0:
            raise UserError(
                f'--reference-max {max_temperature_k} K: the mechanical pump stays '
                f'below it even at the minimum ratio'
            )
        return brentq(excess, low, high, xtol=1e-12, rtol=1e-4)

    def region_heat_kw(self, run):
        """{region: lap-mean gas-side heat kW}."""
        return self.loop.region_heat_kw(run)


def detailed_payload(study, run, reference=None):
    """The metrics of a run in the DESIGN.md schema plus positions and heat by region."""
    metrics = dict(run.metrics)
    out = {
        'metrics': metrics,
        'positions': run.positions,
        'heat_flow_by_region_kw': study.region_heat_kw(run),
        'command_position': study.plant.command_position,
    }
    if reference is not None:
        saving_kw, share = heat_saving(run.metrics, reference.metrics)
        metrics['heat_saving_kw'] = saving_kw
        out['heat_saving_share'] = share
        ref_regions = study.region_heat_kw(reference)
        out['heat_saving_by_region_kw'] = {
            k: ref_regions[k] - v for k, v in out['heat_flow_by_region_kw'].items()
        }
    return out
