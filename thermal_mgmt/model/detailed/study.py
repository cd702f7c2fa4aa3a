"""Lap studies on the detailed plant: runs from the plant's start, the mechanical reference.

Every run starts from `DetailedPlant.start`, runs `warmup_laps` laps and scores the next one, so
runs are independent of each other and of their order. The start is the steady state of the
lap-mean boundary at the pump's flow: m_0 for the laws that close the loop on the temperature
(feed-forward, PID, FF + PID: the pump at m_0 and a PID at its bias, the graph's start too), and
for the mechanical pump its own flow over the lap (ratio x speed through the pump's lag, known
before the run), the pump at that flow: the reference then starts where its lap returns to, so
its lap maximum is that of its periodic lap from the first lap on (the 407 K maximum at Indy 1
is reachable with `--laps 1` as with warm-up laps).

The mechanical calibration (`mechanical_ratio`) finds the ratio whose lap maximum at the command
position is the given K within REFERENCE_TOLERANCE_K: its first guess comes from steady states
(cheap: no lap), then each lap refits a steady-state model of the lap maximum, kept inside what
the laps bracket (three laps on the default lap), and its result is kept on disk by content
(`reference`), so a calibration runs once per lap, configs and code. On the shipped cases the
first guess is the ratio found there (`reference.shipped_ratio`): one run confirms it.
"""

from contextlib import nullcontext

import numpy as np

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.detailed import reference
from thermal_mgmt.model.metric_rows import row_from_metrics
from thermal_mgmt.model.metrics import heat_saving
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.model.validation import check_targets

# --match-max on the detailed plant: the target to this, K (with the PID in the loop the lap's
# maximum moves by up to ~10 K per K of target)
MATCH_TOLERANCE_K = 1e-5
# the mechanical calibration: the lap maximum within this of the requested one, K
REFERENCE_TOLERANCE_K = 5e-3
# the calibration's steady-state guesses average the boundary over every this many steps
GUESS_SAMPLE_STEPS = 10
# the calibration's step where its model points the wrong way: the ratio x or / this
MAX_RATIO_STEP = 1.6


class DetailedStudy:
    """A detailed plant on a lap: runs from `plant.start` and the mechanical reference.

    `progress(total, label, unit)`, when given, makes a bar (a context manager with
    `update(n)`) for every run, counted in steps.
    """

    def __init__(self, config, lap, plant, dt_s=None, warmup_laps=1, progress=None):
        if warmup_laps < 0:
            raise UserError(f'--laps: at least 1 lap (got {warmup_laps + 1})')
        self.config, self.lap, self.plant = config, lap, plant
        self.loop = PlantLoop(config, lap, plant, dt_s)
        self.dt_s = self.loop.dt_s
        self.warmup_laps = warmup_laps
        self.progress = progress
        self.calibration_laps = 0   # detailed laps the last `mechanical_ratio` ran (0: cached)
        self._root_run = None   # (ratio, PlantRun) of the last `mechanical_ratio`
        self._last_ratio = None   # the last calibration's root: the next one's first guess
        self._start_state = None   # `plant.start` at m_0 (`get_state`): the same for every run

    @property
    def laps(self):
        """Laps per run (warm-up + scored)."""
        return self.warmup_laps + 1

    def start(self, strategy, ratio=None):
        """Put the plant at the start of a run of `strategy` (module docstring); the pump's flow.

        The start at m_0 is computed once (or read from the disk, `reference`) and restored for
        the next runs (`get_state`).
        """
        if strategy == 'mechanical':
            flows = self.loop.mechanical_flows(ratio)
            self.plant.start(self.lap, self.dt_s, flows)
            return float(flows[-1])
        if not hasattr(self.plant, 'steady_start'):   # its start is cheap (e.g. an FMU's reset)
            self.plant.start(self.lap, self.dt_s)
            return self.config.initial_flow_kg_s
        if self._start_state is None:
            self._start_state = reference.load_start(self)
        if self._start_state is None:
            self.plant.start(self.lap, self.dt_s)
            self._start_state = self.plant.get_state()
            reference.store_start(self, self._start_state)
        else:
            self.plant.set_state(self._start_state)
        return self.config.initial_flow_kg_s

    def _bar(self, label):
        if self.progress is None:
            return nullcontext(None)
        return self.progress(self.laps * self.loop.steps_per_lap, label, unit='step')

    def run(self, strategy, target_k=None, target_coasting_k=None, ratio=None, pid_params=None,
            label=None):
        """One run from the plant's start (`start`); the PlantRun of the scored lap."""
        if strategy == 'mechanical' and ratio is None:
            raise UserError('the mechanical strategy needs its ratio (kg/s per rpm)')
        found, self._root_run = self._root_run, None
        if strategy == 'mechanical' and found is not None and found[0] == ratio:
            return found[1]   # `mechanical_ratio` ran it (runs are deterministic)
        flow = self.start(strategy, ratio)
        with self._bar(label or f'{strategy}, {self.laps} lap(s)') as bar:
            return self.loop.run(
                strategy,
                target_k=target_k,
                target_coasting_k=target_coasting_k,
                ratio=ratio,
                pid_params=pid_params,
                laps=self.laps,
                flow_kg_s=flow,
                progress=None if bar is None else bar.update,
            )

    def check_targets(self, target_k=None, target_coasting_k=None):
        """(target, coasting target) K of a run, the config's where not given (`Simulator`'s)."""
        return check_targets(target_k, target_coasting_k, self.config.control.target_k)

    def run_sets(self, strategy, gain_sets, target_k=None, target_coasting_k=None):
        """Metric rows (sets x kernel.N_METRICS, `model.metric_rows`) of PID gain sets.

        The lumped `Simulator.run_sets`'s interface: row i has kP, kI, kD of `gain_sets[i]`
        (the other PID parameters the config's); one run per set, each from the plant's start.
        """
        from dataclasses import replace

        from thermal_mgmt.model.kernel import N_METRICS

        base = self.config.control.pid
        rows = []
        for gains in np.atleast_2d(gain_sets):
            pid = replace(base, kp_kg_k_s=float(gains[0]), ki_kg_k_s2=float(gains[1]),
                          kd_kg_k=float(gains[2]))
            run = self.run(strategy, target_k=target_k, target_coasting_k=target_coasting_k,
                           pid_params=pid)
            rows.append(row_from_metrics(run.metrics, run.lap_change_k))
        return np.array(rows, dtype=float).reshape(len(rows), N_METRICS)

    def target_for_max(self, strategy, max_temperature_k, offset_coasting_k=0.0):
        """The target whose scored lap's maximum at the command position is the given K.

        The coasting target keeps `offset_coasting_k`; the bracket is the lumped
        `Simulator.target_for_max`'s, the target found to MATCH_TOLERANCE_K.
        """
        from scipy.optimize import brentq  # here: scipy.optimize takes 0.5 s to import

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

    def mechanical_ratio(self, max_temperature_k, guess=None, option='--reference-max',
                         tolerance_k=REFERENCE_TOLERANCE_K):
        """The speed-to-flow ratio whose lap maximum at the command position is the given K.

        Within `tolerance_k`; from the cache when this calibration ran before (`reference`).
        The first guess: the ratio shipped for this case (`reference.shipped_ratio`), else
        `guess` (e.g. the lumped model's ratio), else this study's last root (a --match-max
        after the reference), else the steady states'. The run at the root is kept for the next
        `run('mechanical', ratio=root)`. A maximum the pump cannot reach within its flow limits
        is a UserError naming `option` and the values that can be reached. The cache keeps one
        entry per case whatever the tolerance: another tolerance runs with the cache off
        (`tools/reference_ratios.py`).
        """
        with reference.exclusive(self, max_temperature_k):   # another process on it: wait
            cached = reference.load(self, max_temperature_k)
            if cached is not None:
                self.calibration_laps = 0
                self._root_run = cached
                self._last_ratio = cached[0]
                return cached[0]
            guess = reference.shipped_ratio(self, max_temperature_k) or guess or self._last_ratio
            search = _Calibration(self, max_temperature_k, option, tolerance_k)
            ratio, run = search.solve(guess)
            reference.store(self, max_temperature_k, ratio, run)
        self._root_run = (ratio, run)
        self._last_ratio = ratio
        return ratio

    def steady_temperature_k(self, ratio):
        """The command position's steady state under the mechanical pump's lap-mean boundary.

        The calibration's cheap estimate of the lap (about its mean): the boundary averaged
        over every GUESS_SAMPLE_STEPS-th step; leaves the plant there.
        """
        flows = self.loop.mechanical_flows(ratio)
        if not hasattr(self.plant, 'steady_start'):   # e.g. an FMU: one lap's mean instead
            self.plant.start(self.lap, self.dt_s, flows)
            run = self.loop.run('mechanical', ratio=ratio, laps=1, flow_kg_s=flows[-1])
            return run.metrics['mean_temperature_k']
        means = 0.5 * (flows + np.roll(flows, 1))
        every = slice(None, None, GUESS_SAMPLE_STEPS)
        self.plant.steady_start(means[every], self.loop.speed_rpm[every],
                                self.loop.full_load[every])
        return self.plant.temperature_k

    def region_heat_kw(self, run):
        """{region: lap-mean gas-side heat kW}."""
        return self.loop.region_heat_kw(run)


class _Calibration:
    """The search of `DetailedStudy.mechanical_ratio` (module docstring); each lap runs once."""

    def __init__(self, study, max_temperature_k, option, tolerance_k):
        self.study, self.target_k, self.option = study, float(max_temperature_k), option
        self.tolerance_k = tolerance_k
        pump = study.config.pump
        top = float(study.loop.speed_rpm.max())
        self.low, self.high = pump.min_flow_kg_s / top, pump.max_flow_kg_s / top
        self.runs = {}
        self._steady = {}

    def excess(self, ratio):
        """Lap maximum - requested maximum (K) of the run at `ratio` (a detailed run)."""
        if ratio not in self.runs:
            study = self.study
            self.runs[ratio] = study.run(
                'mechanical', ratio=ratio,
                label=f'reference: {ratio * 1000:.4f} kg/s per 1000 rpm')
            study.calibration_laps += study.laps
        return self.runs[ratio].metrics['max_temperature_k'] - self.target_k

    def steady(self, ratio):
        """The steady-state estimate of the command position at `ratio` (memoised)."""
        if ratio not in self._steady:
            self._steady[ratio] = self.study.steady_temperature_k(ratio)
        return self._steady[ratio]

    def steady_ratio(self, temperature_k):
        """The ratio whose steady estimate is `temperature_k`, clipped to the pump's range."""
        from scipy.optimize import brentq

        def offset(ratio):
            return self.steady(ratio) - temperature_k

        if offset(self.high) >= 0:
            return self.high
        if offset(self.low) <= 0:
            return self.low
        return brentq(offset, self.low, self.high, rtol=1e-3)

    def solve(self, guess=None):
        """(ratio, PlantRun at it): laps until the lap maximum is within the tolerance."""
        self.study.calibration_laps = 0
        laps = []   # (ratio, steady estimate K, lap maximum - target K)
        ratio = self.steady_ratio(self.target_k) if guess is None else guess
        ratio = min(max(ratio, self.low), self.high)
        for _ in range(40):
            excess = self.excess(ratio)
            if abs(excess) <= self.tolerance_k:
                return ratio, self.runs[ratio]
            laps.append((ratio, self.steady(ratio), excess))   # a steady solve: only if needed
            ratio = self._next(laps)
        raise RuntimeError(f'the mechanical calibration did not converge: {laps}')

    def _next(self, laps):
        """The next ratio to run: the steady-state model, kept inside what the laps bracket.

        The lap maximum is modelled as the steady estimate plus a swing linear in it, fitted
        to the two laps nearest the target (one lap: a constant swing).
        """
        target = self.target_k
        near = sorted(laps, key=lambda lap: abs(lap[2]))[:2]
        r1, s1, e1 = near[0]
        swing, slope = e1 + target - s1, 0.0
        if len(near) == 2 and near[1][1] != s1:
            slope = (swing - (near[1][2] + target - near[1][1])) / (s1 - near[1][1])
        slope = max(slope, -0.9)   # the steady estimate and the maximum rise together
        candidate = self.steady_ratio((target - swing + slope * s1) / (1.0 + slope))
        hot = [lap for lap in laps if lap[2] > 0]    # too hot: more flow
        cold = [lap for lap in laps if lap[2] < 0]
        if hot and cold:
            a, fa = max(hot)[0], max(hot)[2]
            b, fb = min(cold)[0], min(cold)[2]
            inside = min(a, b) < candidate < max(a, b) and candidate not in self.runs
            if not inside:
                candidate = (a * fb - b * fa) / (fb - fa)   # the laps' own secant
                width = abs(b - a)
                if min(abs(candidate - a), abs(candidate - b)) < 0.1 * width:
                    candidate = 0.5 * (a + b)
            return candidate
        ends = hot if hot else cold
        edge = max(ends)[0] if hot else min(ends)[0]
        bound = self.high if hot else self.low
        if edge == bound:
            self._unreachable(bound, max(ends)[2] if hot else min(ends)[2])
        beyond = candidate > edge if hot else candidate < edge
        if not beyond or candidate in self.runs:
            candidate = edge * MAX_RATIO_STEP if hot else edge / MAX_RATIO_STEP
        return min(max(candidate, self.low), self.high)

    def _unreachable(self, ratio, excess_k):
        maximum = excess_k + self.target_k
        place = (f"the detailed plant's {self.study.plant.command_position} on "
                 f'{self.study.lap.source}')
        pump = self.study.config.pump
        if excess_k > 0:
            raise UserError(
                f'{self.option} {self.target_k:g} K: the mechanical pump cannot keep {place} '
                f'that cool within {pump.max_flow_kg_s} kg/s (lap maximum {maximum:.1f} K at '
                f'the largest ratio): give {self.option} {np.ceil(maximum * 10) / 10:g} or higher'
            )
        raise UserError(
            f'{self.option} {self.target_k:g} K: the mechanical pump keeps {place} below it '
            f'even at {pump.min_flow_kg_s} kg/s (lap maximum {maximum:.1f} K at the smallest '
            f'ratio): give {self.option} {np.floor(maximum * 10) / 10:g} or lower'
        )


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
