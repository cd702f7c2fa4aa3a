"""The metrics row of `run_sets` (the compiled kernel's layout) and a lap's metrics dict.

Every plant's `run_sets` (the lumped `Simulator`'s compiled sets, a `DetailedStudy`'s runs one
after the other) returns rows in the kernel's layout; these convert between the two. The compiled
model (numba) is imported where it is used: the CLI builds its parser without it.
"""
import numpy as np


def row_columns():
    """{metric key: run_sets column} in METRIC_KEYS order.

    The lap's duration is not a column; heat is W there, kW in the metrics.
    """
    from thermal_mgmt.model import kernel
    return {
        'mean_temperature_k': kernel.M_MEAN_T, 'std_temperature_k': kernel.M_STD_T,
        'min_temperature_k': kernel.M_MIN_T, 'max_temperature_k': kernel.M_MAX_T,
        'mean_flow_kg_s': kernel.M_MEAN_FLOW, 'mean_heat_flow_kw': kernel.M_MEAN_HEAT,
        'mean_hydraulic_power_w': kernel.M_MEAN_HYD, 'max_hydraulic_power_w': kernel.M_MAX_HYD,
        'std_hydraulic_power_w': kernel.M_STD_HYD, 'lap_change_k': kernel.M_LAP_CHANGE,
    }


def metrics_from_row(row, duration_s):
    """A run_sets metrics row as the METRIC_KEYS dict (heat flow converted W -> kW)."""
    out = {key: float(row[col]) for key, col in row_columns().items()}
    out['mean_heat_flow_kw'] /= 1e3
    out['duration_s'] = float(duration_s)
    del out['lap_change_k']
    return out


def row_from_metrics(metrics, lap_change_k=None):
    """The run_sets metrics row of a lap's metrics dict: the inverse of `metrics_from_row`.

    Every column is set: heat flow kW -> W, the lap-to-lap change NaN where there is none (one
    lap), as the compiled run_sets has it.
    """
    from thermal_mgmt.model import kernel
    row = np.full(kernel.N_METRICS, np.nan)
    for key, col in row_columns().items():
        if key == 'lap_change_k':
            row[col] = np.nan if lap_change_k is None else lap_change_k
        else:
            row[col] = metrics[key] * (1e3 if key == 'mean_heat_flow_kw' else 1.0)
    return row


