"""Lap studies on the detailed plant: runs from the plant's start, the mechanical reference.

Every run starts from `DetailedPlant.start` (the steady state of the lap-mean boundary at the
pump's start flow m_0; the pump at m_0, a PID at its bias: the graph's start too), runs
`warmup_laps` laps and scores the next one, so runs are independent of each other and of their
order.
"""

from scipy.optimize import brentq

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.detailed.loop import PlantLoop
from thermal_mgmt.model.metrics import heat_saving

# --match-max on the detailed plant: the target to this, K (with the PID in the loop the lap's
# maximum moves by up to ~10 K per K of target)
MATCH_TOLERANCE_K = 1e-5


class DetailedStudy:
    """A detailed plant on a lap: runs from `plant.start` and the mechanical reference."""

    def __init__(self, config, lap, plant, dt_s=None, warmup_laps=1):
        if warmup_laps < 0:
            raise UserError(f'--laps: at least 1 lap (got {warmup_laps + 1})')
        self.config, self.lap, self.plant = config, lap, plant
        self.loop = PlantLoop(config, lap, plant, dt_s)
        self.dt_s = self.loop.dt_s
        self.warmup_laps = warmup_laps
        self._root_run = None   # (ratio, PlantRun) of the last `mechanical_ratio`

    @property
    def laps(self):
        """Laps per run (warm-up + scored)."""
        return self.warmup_laps + 1

    def run(self, strategy, target_k=None, target_coasting_k=None, ratio=None, pid_params=None):
        """One run from the plant's start (`plant.start`); the PlantRun of the scored lap."""
        if strategy == 'mechanical' and ratio is None:
            raise UserError('the mechanical strategy needs its ratio (kg/s per rpm)')
        found, self._root_run = self._root_run, None
        if strategy == 'mechanical' and found is not None and found[0] == ratio:
            return found[1]   # `mechanical_ratio` ran it (runs are deterministic)
        self.plant.start(self.lap)
        return self.loop.run(
            strategy,
            target_k=target_k,
            target_coasting_k=target_coasting_k,
            ratio=ratio,
            pid_params=pid_params,
            laps=self.laps,
        )

    def target_for_max(self, strategy, max_temperature_k, offset_coasting_k=0.0):
        """The target whose scored lap's maximum at the command position is the given K.

        The coasting target keeps `offset_coasting_k`; the bracket is the lumped
        `Simulator.target_for_max`'s, the target found to MATCH_TOLERANCE_K.
        """
        def excess(target):
            run = self.run(strategy, target_k=target, target_coasting_k=target + offset_coasting_k)
            return run.metrics['max_temperature_k'] - max_temperature_k

        low = max(max_temperature_k - 60.0, self.config.engine.inlet_water_temperature_k + 5.0)
        high = max_temperature_k + 20.0
        if excess(low) > 0 or excess(high) < 0:
            raise UserError(
                f'--match-max {max_temperature_k} K: {strategy} cannot reach that maximum at '
                f'{self.plant.command_position} with a target in {low:.0f}..{high:.0f} K'
            )
        return brentq(excess, low, high, xtol=MATCH_TOLERANCE_K)

    def mechanical_ratio(self, max_temperature_k, guess=None):
        """The speed-to-flow ratio whose lap maximum at the command position is the given K.

        With a `guess` (e.g. the lumped model's ratio) the root is bracketed outward from it
        first (x1.6 per run), which saves the runs (two laps each) of the full bracket. Every
        ratio runs once (brentq asks for the bracket's ends again), and the run at the root is
        kept for the next `run('mechanical', ratio=root)`.
        """
        pump = self.config.pump
        top = float(self.loop.speed_rpm.max())
        low, high = pump.min_flow_kg_s / top, pump.max_flow_kg_s / top
        runs = {}

        def excess(ratio):
            if ratio not in runs:
                runs[ratio] = self.run('mechanical', ratio=ratio)
            return runs[ratio].metrics['max_temperature_k'] - max_temperature_k

        def solve(a, b):
            root = brentq(excess, a, b, xtol=1e-12, rtol=1e-4)
            self._root_run = (root, runs[root]) if root in runs else None
            return root

        if guess is not None:
            a = min(max(low, guess), high)
            hot = excess(a) > 0
            while a != (high if hot else low):
                b = min(high, 1.6 * a) if hot else max(low, a / 1.6)
                if (excess(b) > 0) != hot:
                    return solve(*sorted((a, b)))
                a = b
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
        return solve(low, high)

    def region_heat_kw(self, run):
        """{region: lap-mean gas-side heat kW}."""
        return self.loop.region_heat_kw(run)


def detailed_payload(study, run, reference=None):
    """The metrics of a run (docs/interfaces.md) plus positions and heat by region."""
    metrics = dict(run.metrics)
    out = {
        'metrics': metrics,
        'positions': run.positions,
        'heat_flow_by_region_kw': study.region_heat_kw(run),
        'command_position': study.plant.command_position,
    }
    if run.boiling is not None:
        out['boiling'] = run.boiling
    if reference is not None:
        saving_kw, share = heat_saving(run.metrics, reference.metrics)
        metrics['heat_saving_kw'] = saving_kw
        out['heat_saving_share'] = share
        ref_regions = study.region_heat_kw(reference)
        out['heat_saving_by_region_kw'] = {
            k: ref_regions[k] - v for k, v in out['heat_flow_by_region_kw'].items()
        }
    return out
