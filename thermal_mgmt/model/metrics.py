"""Lap metrics, one schema for simulate, sweep, montecarlo and analyze (docs/model.md).

Samples are the values at the start of every control step of the scored lap (a bag gives the
same: one plant message per step); the standard deviation is the population one.
"""
import numpy as np

from thermal_mgmt.model.physics import hydraulic_power_w, saturation_temperature_k

METRIC_KEYS = ('mean_temperature_k', 'std_temperature_k', 'min_temperature_k', 'max_temperature_k',
               'mean_flow_kg_s', 'mean_heat_flow_kw', 'mean_hydraulic_power_w',
               'max_hydraulic_power_w', 'std_hydraulic_power_w', 'duration_s')
# Reported where the water temperature is known (simulate, sweep); not a Monte Carlo column.
BOILING_KEY = 'min_boiling_margin_k'
# The metrics whose change from one lap to the next says whether a run is periodic: it is when
# they change by at most PERIODIC_TOLERANCE_K (`simulate`'s `periodic`).
PERIODIC_TOLERANCE_K = 0.01
TEMPERATURE_METRICS = ('mean_temperature_k', 'std_temperature_k', 'min_temperature_k',
                       'max_temperature_k')


def lap_metrics(temperature_k, flow_kg_s, heat_flow_w, duration_s, hydraulics,
                water_temperature_k=None, coolant_pressure_pa=None):
    """The metrics dict of one lap's samples (arrays of equal length).

    With the water temperature and the coolant pressure it adds `min_boiling_margin_k`: the
    least T_sat(p) - T_w over the lap (negative: the water crossed saturation; neither model
    has boiling, so the results beyond it are not physical).
    """
    temperature_k = np.asarray(temperature_k, dtype=float)
    flow_kg_s = np.asarray(flow_kg_s, dtype=float)
    power_w = hydraulic_power_w(flow_kg_s, hydraulics.reference_pressure_drop_pa,
                                hydraulics.reference_flow_kg_s, hydraulics.water_density_kg_m3)
    metrics = {
        'mean_temperature_k': float(temperature_k.mean()),
        'std_temperature_k': float(temperature_k.std()),
        'min_temperature_k': float(temperature_k.min()),
        'max_temperature_k': float(temperature_k.max()),
        'mean_flow_kg_s': float(flow_kg_s.mean()),
        'mean_heat_flow_kw': float(np.mean(heat_flow_w)) / 1e3,
        'mean_hydraulic_power_w': float(power_w.mean()),
        'max_hydraulic_power_w': float(power_w.max()),
        'std_hydraulic_power_w': float(power_w.std()),
        'duration_s': float(duration_s),
    }
    if water_temperature_k is not None and coolant_pressure_pa is not None:
        metrics[BOILING_KEY] = (saturation_temperature_k(coolant_pressure_pa)
                                - float(np.max(water_temperature_k)))
    return metrics


def lap_change_k(metrics, previous):
    """The largest change of the temperature metrics from the `previous` lap's to `metrics`."""
    return max(abs(metrics[key] - previous[key]) for key in TEMPERATURE_METRICS)


def heat_saving(metrics, reference_metrics):
    """Heat saving against a reference run: kW and share of the reference's heat to the water."""
    saving_kw = reference_metrics['mean_heat_flow_kw'] - metrics['mean_heat_flow_kw']
    return saving_kw, saving_kw / reference_metrics['mean_heat_flow_kw']
