"""Figures of the offline studies, like the paper's: feasible range and Monte Carlo heat maps.

Every figure is saved to a temporary file beside its destination and renamed into place, so a
crash never leaves half a PNG.
"""

import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from thermal_mgmt.atomic import atomic_output  # noqa: E402

MC_MAPS = (
    # file name, x gain, y gain, metric, colour-bar label
    ('map_kp_ki_std.png', 'kp', 'ki', 'std_temperature_k', 'temperature std (K)'),
    ('map_kp_kd_std.png', 'kp', 'kd', 'std_temperature_k', 'temperature std (K)'),
    ('map_kp_ki_hydraulic.png', 'kp', 'ki', 'mean_hydraulic_power_w', 'mean hydraulic power (W)'),
    ('map_kp_kd_hydraulic.png', 'kp', 'kd', 'mean_hydraulic_power_w', 'mean hydraulic power (W)'),
    ('map_kp_ki_hydraulic_std.png', 'kp', 'ki', 'std_hydraulic_power_w',
     'hydraulic power std (W)'),
)
PARETO_PNG = 'pareto.png'
# Fixed margins for the Monte Carlo's six figures of one layout: tight_layout measures every
# text extent first and took most of their drawing time.
_MC_MARGINS = {'left': 0.13, 'right': 0.97, 'bottom': 0.11, 'top': 0.92}
_LABELS = {'kp': r'$k_P$ (kg/(K s))', 'ki': r'$k_I$ (kg/(K s$^2$))', 'kd': r'$k_D$ (kg/K)'}


def save_figure(figure, path):
    """Save a figure whole or not at all, and close it."""
    try:
        with atomic_output(path, suffix='.png') as temp:
            figure.savefig(temp, dpi=120, format='png')
    finally:
        plt.close(figure)


def plot_sweep(result, path):
    """Paper fig. FeasibleRange a) and b): mean with min/max band; std, limit and reference."""
    rows = result['rows']
    target = np.array([r['target_k'] for r in rows])
    mean = np.array([r['mean_temperature_k'] for r in rows])
    low = np.array([r['min_temperature_k'] for r in rows])
    high = np.array([r['max_temperature_k'] for r in rows])
    std = np.array([r['std_temperature_k'] for r in rows])
    ref = result['reference']
    figure, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax_a.fill_between(target, low, high, color='tab:blue', alpha=0.2, label='lap min..max')
    ax_a.plot(target, mean, 'o-', color='tab:blue', ms=3, label='lap mean')
    ax_a.plot(target, target, '--', color='grey', lw=1, label='mean = target')
    span = result['feasible_range']
    ax_a.set_title(f'a) mean temperature, feasible range {span["span_k"]:.1f} K')
    ax_a.set_xlabel('target temperature (K)')
    ax_a.set_ylabel('head temperature (K)')
    ax_a.legend(loc='upper left', fontsize=8)
    ax_a.grid(alpha=0.3)
    ax_b.plot(target, std, 'o-', color='tab:red', ms=3, label=result['strategy'])
    ax_b.axhline(result['std_limit_k'], color='k', ls='--', lw=1,
                 label=f'limit {result["std_limit_k"]:g} K')
    ax_b.axhline(ref['std_temperature_k'], color='tab:green', ls=':', lw=1.5,
                 label=f'mechanical pump (max {ref["max_temperature_k"]:g} K): '
                       f'{ref["std_temperature_k"]:.2f} K')
    limited = result['std_limited_range']
    title = 'b) temperature std'
    if limited:
        title += f', range within limit {limited["span_k"]:.1f} K'
    ax_b.set_title(title)
    ax_b.set_xlabel('target temperature (K)')
    ax_b.set_ylabel('lap std of head temperature (K)')
    ax_b.legend(loc='upper left', fontsize=8)
    ax_b.grid(alpha=0.3)
    figure.suptitle(f'Feasible temperature range: {result["strategy"]}, flow limits, '
                    f'coasting offset {result["coasting_offset_k"]:g} K', fontsize=10)
    figure.tight_layout()
    save_figure(figure, path)


def _bins(count):
    return int(np.clip(round(np.sqrt(count / 4.0)), 4, 40))


def plot_gain_map(gains, values, x, y, label, ranges, target_k, path, title_metric):
    """Scattered samples binned to a grid (binned mean) in one gain plane."""
    index = {'kp': 0, 'ki': 1, 'kd': 2}
    bins = _bins(len(values))
    box = [ranges[x], ranges[y]]
    sums, x_edges, y_edges = np.histogram2d(gains[:, index[x]], gains[:, index[y]], bins=bins,
                                            range=box, weights=values)
    counts = np.histogram2d(gains[:, index[x]], gains[:, index[y]], bins=bins, range=box)[0]
    stat = np.divide(sums, counts, out=np.full_like(sums, np.nan), where=counts > 0)
    figure, ax = plt.subplots(figsize=(6, 4.8))
    figure.subplots_adjust(**_MC_MARGINS)
    # Colour limits at the 5th/95th percentile of the bins: the few sets near kP = 0 (barely any
    # feedback) would otherwise take the whole colour scale; they show as the 'over' colour.
    finite = stat[np.isfinite(stat)]
    vmin, vmax = (np.percentile(finite, [5, 95]) if finite.size else (None, None))
    if vmin is not None and not vmax > vmin:
        vmin = vmax = None
    mesh = ax.pcolormesh(x_edges, y_edges, stat.T, shading='flat', cmap='viridis', vmin=vmin,
                         vmax=vmax)
    figure.colorbar(mesh, ax=ax, label=f'{label}, binned mean', extend='both')
    ax.set_xlabel(_LABELS[x])
    ax.set_ylabel(_LABELS[y])
    ax.set_title(f'Monte Carlo, target {target_k:g} K: {title_metric} in the '
                 f'{x[1].upper()}-{y[1].upper()} plane ({len(values)} sets)', fontsize=9)
    save_figure(figure, path)


def plot_montecarlo(gains, table, metric_keys, ranges, target_k, front, directory, share=0,
                    shares=1):
    """The Monte Carlo's figures: the heat maps of MC_MAPS, then the Pareto front.

    Draws the figures i with i % shares == share (for `workers.FigureWorkers`); returns their
    (i, file name).
    """
    drawn = []
    for i in range(share, len(MC_MAPS) + 1, shares):
        if i == len(MC_MAPS):
            plot_pareto(table, metric_keys, front, target_k, os.path.join(directory, PARETO_PNG))
            drawn.append((i, PARETO_PNG))
            continue
        name, x, y, key, label = MC_MAPS[i]
        metric = {'std_temperature_k': 'temperature spread',
                  'std_hydraulic_power_w': 'hydraulic power spread'}.get(key, 'hydraulic power')
        plot_gain_map(gains, table[:, metric_keys.index(key)], x, y, label, ranges, target_k,
                      os.path.join(directory, name), metric)
        drawn.append((i, name))
    return drawn


def plot_pareto(table, metric_keys, front, target_k, path):
    """All sets and the Pareto front of temperature std vs mean hydraulic power."""
    std = table[:, metric_keys.index('std_temperature_k')]
    power = table[:, metric_keys.index('mean_hydraulic_power_w')]
    figure, ax = plt.subplots(figsize=(6, 4.5))
    figure.subplots_adjust(**_MC_MARGINS)
    ax.scatter(std, power, s=4, alpha=0.3, color='grey', label='sets')
    ax.plot(std[front], power[front], 'o-', color='tab:red', ms=3,
            label=f'Pareto front ({len(front)})')
    ax.set_xlabel('lap std of head temperature (K)')
    ax.set_ylabel('mean hydraulic power (W)')
    ax.set_title(f'Monte Carlo, target {target_k:g} K: spread vs pumping cost', fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(figure, path)


def plot_switch_terms(run_series, changes, path, before_s=0.2, after_s=1.0):
    """Each switch's first second: P, I, D, FF of the incoming PID and the applied command.

    `changes` are the schedule's (effective step, strategy); a non-PID incoming strategy shows
    the command only. Terms are drawn relative to their value at the step before the switch,
    so the small changes stay visible next to large absolute terms.
    """
    time_s = run_series['time_s']
    dt = time_s[1] - time_s[0]
    figure, axes = plt.subplots(len(changes), 1, figsize=(8, 3.2 * len(changes)), squeeze=False)
    for ax, (step, strategy) in zip(axes[:, 0], changes):
        window = slice(max(step - round(before_s / dt), 1), step + round(after_s / dt))
        t = time_s[window] - time_s[step]
        command = run_series['command_kg_s'][window]
        ax.plot(t, command - run_series['command_kg_s'][step - 1], 'k-', lw=2,
                label='applied command')
        if f'{strategy}_p_kg_s' in run_series:    # a PID candidate: its terms
            for term, colour in (('p', 'tab:blue'), ('i', 'tab:orange'), ('d', 'tab:green'),
                                 ('ff', 'tab:red')):
                values = run_series[f'{strategy}_{term}_kg_s']
                ax.plot(t, values[window] - values[step - 1], color=colour, lw=1.2,
                        label=f'{term.upper()} ({values[step - 1]:+.2f} kg/s before)')
        ax.axvline(0.0, color='grey', ls='--', lw=1)
        load = 'full load' if run_series['full_load'][step] else 'coasting'
        ax.set_title(f'switch to {strategy} at {time_s[step]:.2f} s ({load}); change from the '
                     'step before the switch', fontsize=9)
        ax.set_xlabel('time from the switch (s)')
        ax.set_ylabel('change (kg/s)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    figure.tight_layout()
    save_figure(figure, path)


def plot_anticyclical(result, path):
    """Lap std against lap mean: anticyclical pairs and the constant targets of equal mean."""
    rows = result['rows']
    figure, ax = plt.subplots(figsize=(6.5, 4.5))
    for key, marker, colour, label in (('anticyclical', 'o', 'tab:red', 'anticyclical target'),
                                       ('constant', 's', 'tab:blue', 'constant target')):
        ax.plot([r[key]['mean_temperature_k'] for r in rows],
                [r[key]['std_temperature_k'] for r in rows], marker, color=colour, label=label)
    for r in rows:
        ax.annotate(f'{r["target_k"]:g}/{r["target_coasting_k"]:g} K vs '
                    f'{r["constant_target_k"]:.1f} K',
                    (r['anticyclical']['mean_temperature_k'],
                     r['anticyclical']['std_temperature_k']),
                    textcoords='offset points', xytext=(6, 4), fontsize=7)
    ax.set_xlabel('lap mean head temperature (K)')
    ax.set_ylabel('lap std of head temperature (K)')
    ax.set_title(f'{result["strategy"]}: anticyclical vs constant target at equal lap mean',
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figure.tight_layout()
    save_figure(figure, path)
