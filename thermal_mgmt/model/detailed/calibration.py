"""Calibration of the detailed plant's open parameters against the paper's 3D results.

The fit moves only the parameters in `PARAMETERS`, each inside its documented physical bound,
to the paper's figures (`TARGETS`), with the 407 K mechanical reference kept reachable as a
constraint. Each evaluation is a set of steady states of the full model (the lap-mean boundary
of the lap at a constant flow, `DetailedPlant.steady_start`), which reproduce the dynamic lap
means to about 1 K: the range's ends are the steady states at the pump's limits; the reference's
heat is the steady state whose command-position temperature is the reference's lap mean
(`REFERENCE_MEAN_BELOW_MAX_K` under its 407 K maximum). The fitted set is then checked on the
dynamic model (`studies.paper_figures`), which is what the tests and docs report.

A target the bounds do not let through is a finding: the report names the parameters that ended
at a bound.
"""

from dataclasses import dataclass

import numpy as np

REFERENCE_MEAN_BELOW_MAX_K = 10.0  # the mechanical reference's lap mean under its maximum
REACHABLE_MARGIN_K = 10.5  # the range's low end must lie this far under the reference maximum
FLOWS_KG_S = (0.25, 0.8, 2.0, 4.5)  # the steady states of one evaluation
JET_HTC_LIMIT_W_M2_K = 70e3  # what impinging jets reach on the jacket floor (at 4.5 kg/s)
LAP_SAMPLE_S = 0.1  # the lap-mean boundary's samples


@dataclass(frozen=True)
class Parameter:
    """A calibrated value: its key in config/detailed.yaml, its bound and the bound's source."""

    section: str
    key: str
    low: float
    high: float
    source: str


PARAMETERS = (
    Parameter('water', 'htc_correction', 0.7, 1.3,
              'the scatter of Gnielinski-type correlations in jackets (+/-30 %)'),
    Parameter('water', 'deck_jet_htc_factor', 1.0, 6.0,
              'transfer-hole jets on the floor over the deck; h <= 70 kW/(m2 K) at 4.5 kg/s'),
    Parameter('water', 'bridge_diameter_m', 0.003, 0.006,
              'drilled exhaust-bridge passages of race heads'),
    Parameter('water', 'head_loss_coefficient', 1.0, 10.0,
              'head jacket bends and gasket transfer holes'),
    Parameter('water', 'block_loss_coefficient', 1.0, 20.0,
              'block jacket and gasket transfer holes: a block share of about 10-30 %'),
    Parameter('gas', 'deck_htc_factor', 0.3, 1.0,
              'the deck\'s share of the chamber HTC (Woschni on the chamber area)'),
    Parameter('gas', 'exhaust_htc_factor', 0.5, 1.5,
              'exhaust-port HTC against the chamber\'s (port correlations, Caton-Heywood type)'),
)


@dataclass(frozen=True)
class Target:
    """A paper figure the fit aims at: name, value, scale of its residual, source."""

    name: str
    value: float
    scale: float
    source: str


TARGETS = (
    Target('feasible_range_k', 130.0, 10.0, 'paper, conclusions: 130 K'),
    Target('feasible_high_k', 510.0, 20.0, 'paper, section 4.4: up to 510 K'),
    Target('saving_kw', 8.0, 1.5, 'paper, conclusions: about 8 kW'),
    Target('saving_share', 0.15, 0.03, 'paper, conclusions: about 15 %'),
)


def steady_figures(plant, lap, reference_max_k):
    """The figures of one parameter set from steady states (module docstring)."""
    speed, full = lap.steps(LAP_SAMPLE_S)
    temps, heats, jets = [], [], 0.0
    for flow in FLOWS_KG_S:
        plant.steady_start(flow, speed, full)
        temps.append(plant.temperature_k)
        heats.append(plant.get_state()[1].sum())
        if flow == FLOWS_KG_S[-1]:
            jets = plant.params.water['deck_jet_htc_factor'] * plant.params.water[
                'htc_correction'] * plant.boundary.last_htc_w_m2_k[0]
    temps, heats = np.array(temps), np.array(heats)
    low, high = temps[-1], temps[0]
    # the reference's heat: the steady state at its lap mean, by log-flow interpolation
    ref_mean = reference_max_k - REFERENCE_MEAN_BELOW_MAX_K
    log_flow = np.log(FLOWS_KG_S)
    order = np.argsort(temps)
    m_ref = np.exp(np.interp(ref_mean, temps[order], log_flow[order]))
    q_ref = np.interp(np.log(m_ref), log_flow, heats)
    saving = q_ref - heats[0]
    return {
        'feasible_low_k': float(low),
        'feasible_high_k': float(high),
        'feasible_range_k': float(high - low),
        'reference_flow_kg_s': float(m_ref),
        'heat_to_water_reference_kw': float(q_ref / 1e3),
        'saving_kw': float(saving / 1e3),
        'saving_share': float(saving / q_ref),
        'reachable_margin_k': float(reference_max_k - REACHABLE_MARGIN_K - low),
        'jet_htc_at_max_flow_w_m2_k': float(jets),
    }


def residuals(figures):
    """Scaled residuals: the targets', then the constraints' (zero when met)."""
    out = [(figures[t.name] - t.value) / t.scale for t in TARGETS]
    out.append(max(0.0, -figures['reachable_margin_k']) / 0.2)
    out.append(max(0.0, figures['jet_htc_at_max_flow_w_m2_k'] - JET_HTC_LIMIT_W_M2_K) / 1e3)
    return np.array(out)


def evaluate(config, detailed, lap, values):
    """Steady figures of `detailed` with the PARAMETERS set to `values` (full model)."""
    from thermal_mgmt.model.detailed.plant import DetailedPlant

    changes = {(p.section, p.key): float(v) for p, v in zip(PARAMETERS, values)}
    params = detailed.with_values(changes).with_engine('full')
    plant = DetailedPlant(config, detailed=params)
    return steady_figures(plant, lap, config.control.reference_max_temperature_k)


def at_bounds(values, tolerance=1e-3):
    """Names of the parameters that ended at a bound (within `tolerance` of their span)."""
    out = []
    for p, v in zip(PARAMETERS, values):
        span = p.high - p.low
        if v <= p.low + tolerance * span:
            out.append(f'{p.section}.{p.key} at its lower bound {p.low}')
        elif v >= p.high - tolerance * span:
            out.append(f'{p.section}.{p.key} at its upper bound {p.high}')
    return out
