"""The coolant's saturation margin on the wetted walls: what a single-phase model must report.

The plant is single-phase, as the paper's. A wall above the saturation temperature at the
system pressure (`engine.coolant_pressure_pa`) would boil locally, so every detailed result
reports the share of the wetted area whose surface is above it and the largest wall superheat.

A water face's surface temperature follows from its cell's: the flux gamma (T_cell - T_w) with
gamma = h / (1 + h d/k) leaves the surface at T_s = T_w + (T_cell - T_w)(1 - gamma d/k).
Sampled every `SAMPLE_STEPS` steps (a 0.1 s grid at the 10 ms period).
"""

import numpy as np

from thermal_mgmt.model.detailed.assemble import WATER

SAMPLE_STEPS = 10


class BoilingMonitor:
    """The wetted faces' surface temperatures against saturation, over the steps since `reset`."""

    def __init__(self, system, boundary, model):
        area = system.group_area.tocoo()
        water = system.group_kind[area.row] == WATER
        self._group = area.row[water]
        self._cells = area.col[water]
        self._area = area.data[water]
        self._resistance = system.group_resistance[self._group]
        basis = getattr(model, 'basis', None)
        # the wetted cells' rows of the reduced basis (a small product per sample)
        self._rows = None if basis is None else np.ascontiguousarray(basis[self._cells])
        self._model = model
        self.saturation_k = boundary.saturation_k
        self.reset()

    def reset(self):
        """Forget the samples."""
        self._count = 0
        self._samples = 0
        self._share_sum = 0.0
        self.share_max = 0.0
        self.superheat_max_k = -np.inf

    def surface_temperatures_k(self, state, gamma, source):
        """Surface temperature (K) of every wetted face (cell order of `system.group_area`)."""
        cells = self._rows @ state if self._rows is not None else self._model.field(state)[
            self._cells]
        g = self._group
        t_w = source[g]
        return t_w + (cells - t_w) * (1.0 - gamma[g] * self._resistance)

    def measure(self, state, gamma, source):
        """(wetted share above saturation, largest superheat K) of one state."""
        surface = self.surface_temperatures_k(state, gamma, source)
        hot = surface > self.saturation_k
        share = float(self._area[hot].sum() / self._area.sum())
        return share, float(surface.max() - self.saturation_k)

    def sample(self, state, gamma, source):
        """Called every step; measures every SAMPLE_STEPS-th."""
        self._count += 1
        if self._count % SAMPLE_STEPS:
            return
        share, superheat = self.measure(state, gamma, source)
        self._samples += 1
        self._share_sum += share
        self.share_max = max(self.share_max, share)
        self.superheat_max_k = max(self.superheat_max_k, superheat)

    def report(self):
        """The JSON block: saturation temperature, shares above it, the largest superheat."""
        return {
            'saturation_temperature_k': self.saturation_k,
            'wetted_share_above_saturation_max': self.share_max,
            'wetted_share_above_saturation_mean': (
                self._share_sum / self._samples if self._samples else 0.0),
            'max_wall_superheat_k': (
                self.superheat_max_k if self._samples else None),
        }


def onset_superheat_k(heat_flux_w_m2, pressure_pa):
    """Wall superheat (K) at the onset of nucleate boiling: Bergles and Rohsenow (1964).

    dT_ONB = 0.556 (q / (1082 p^1.156))^(0.463 p^0.0234), q in W/m^2, p in bar (their SI form,
    water at 1-138 bar; J. Heat Transfer 86, 365-372). Zero flux: zero superheat.
    """
    p_bar = pressure_pa / 1e5
    q = np.maximum(np.asarray(heat_flux_w_m2, dtype=float), 0.0)
    return 0.556 * (q / (1082.0 * p_bar ** 1.156)) ** (0.463 * p_bar ** 0.0234)


CAPPED_ITERATIONS = 60


def capped_steady(plant, flow_kg_s, speed_rpm, full_load):
    """The boiling-capped steady state of the lap-mean boundary (full model).

    `plant.steady_start` first; then every wetted face whose surface would pass the onset of
    nucleate boiling (saturation + `onset_superheat_k` of its flux) is held there: its film is
    replaced by that surface temperature behind the half cell (nucleate boiling carries what
    the single-phase film cannot), iterated until the set of held faces and their fluxes settle.
    Returns (cell temperatures K, wetted share held, heat to the water W).
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    plant.steady_start(flow_kg_s, speed_rpm, full_load)
    gamma, weighted = plant.steady_boundary
    system = plant.system
    faces = system.group_area.tocoo()
    group, cell, area = faces.row, faces.col, faces.data
    wet = system.group_kind[group] == WATER
    resistance = system.group_resistance[group]
    source = np.where(gamma[group] > 0, weighted[group] / np.where(gamma[group] > 0,
                                                                   gamma[group], 1.0), 0.0)
    pressure = plant.config.engine.coolant_pressure_pa
    t_sat = plant.boundary.saturation_k
    state = np.asarray(plant.model.field(plant.get_state()[0]))
    held = np.zeros(group.size, dtype=bool)
    t_hold = np.zeros(group.size)
    for _ in range(CAPPED_ITERATIONS):
        g_face = np.where(held, 1.0 / resistance, gamma[group])
        t_face = np.where(held, t_hold, source)
        conductance = area * g_face
        a = (system.conduction + sparse.diags(np.bincount(cell, conductance, system.cells)))
        new = spsolve(a.tocsc(), np.bincount(cell, conductance * t_face, system.cells))
        flux = g_face * (new[cell] - t_face)           # W/m^2 into the water
        surface = np.where(held, t_hold, source + flux / np.where(
            gamma[group] > 0, gamma[group] / (1.0 - gamma[group] * resistance), 1.0))
        limit = t_sat + onset_superheat_k(flux, pressure)
        now = wet & (held | (surface > limit))
        settled = np.array_equal(now, held) and np.abs(new - state).max() < 1e-6
        held, t_hold, state = now, np.where(now, limit, 0.0), new
        if settled:
            break
    heat = float((area * g_face * (state[cell] - t_face))[wet].sum())
    share = float(area[held].sum() / area[wet].sum())
    return state, share, heat
