"""Figures of the two-stage study and of a plant with several positions.

`plot_study` draws the side-by-side figures of `twostage` (feasible range, std against target,
heat saving: one panel per plant, one line per case); `plot_region_saving` the saved heat by
region (bar chart); `plot_positions` the time series of every measurement position over a lap;
`plot_section` a temperature field on a section (graded cells) with the positions marked.
"""
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from thermal_mgmt.plots.lap import _shade_coasting  # noqa: E402
from thermal_mgmt.plots.studies import save_figure  # noqa: E402

STUDY_FIGURES = (
    # file, metric, y label, title
    ('feasible_range.png', 'mean_temperature_k', 'lap mean at the command position (K)',
     'feasible range'),
    ('std_vs_target.png', 'std_temperature_k', 'lap std at the command position (K)',
     'temperature std against target'),
    ('heat_saving.png', 'heat_saving_kw', 'heat saving against mechanical (kW)',
     'heat saving'),
)
REGION_PNG = 'saving_by_region.png'
POSITIONS_PNG = 'positions.png'
FIELD_PNG = 'field.png'


def _colours(labels):
    cycle = plt.rcParams['axes.prop_cycle'].by_key()['color']
    return {label: cycle[i % len(cycle)] for i, label in enumerate(labels)}


def plot_study(document, directory):
    """The three side-by-side figures of a `twostage` document; returns the file names."""
    import os
    plants = document['plants']
    labels = list(dict.fromkeys(r['case'] for r in document['rows']))
    colours = _colours(labels)
    names = []
    for name, metric, ylabel, title in STUDY_FIGURES:
        figure, axes = plt.subplots(1, len(plants), figsize=(5.5 * len(plants), 4.4), sharey=True,
                                    squeeze=False)
        for ax, plant in zip(axes[0], plants):
            summary = document['summary'][plant]
            for label in labels:
                rows = sorted((r for r in document['rows']
                               if r['plant'] == plant and r['case'] == label),
                              key=lambda r: r['target_k'])
                target = np.array([r['target_k'] for r in rows])
                value = np.array([r[metric] for r in rows])
                feasible = np.array([r['feasible'] for r in rows])
                text = label
                if metric == 'mean_temperature_k':
                    text += f' ({summary[label]["feasible_range_k"]:.0f} K)'
                ax.plot(target, value, '-', color=colours[label], lw=1.2, label=text)
                ax.plot(target[feasible], value[feasible], 'o', color=colours[label], ms=4)
                ax.plot(target[~feasible], value[~feasible], 'o', mfc='none',
                        color=colours[label], ms=4)
            ref = document['references'][plant]
            if metric == 'mean_temperature_k':
                span = np.array(document['targets_k'])
                ax.plot(span, span, '--', color='grey', lw=0.8, label='mean = target')
            elif metric == 'std_temperature_k':
                ax.axhline(ref['std_temperature_k'], color='k', ls=':', lw=1.2,
                           label=f'mechanical {ref["std_temperature_k"]:.2f} K')
            else:
                ax.axhline(0.0, color='grey', lw=0.8)
            ax.set_title(f'{plant}: {title}', fontsize=10)
            ax.set_xlabel('target at full load (K); hollow: infeasible')
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc='best')
        axes[0][0].set_ylabel(ylabel)
        figure.tight_layout()
        save_figure(figure, os.path.join(directory, name))
        names.append(name)
    return names


def plot_region_saving(path, savings, title=''):
    """Bar chart of saved heat by region: `savings` = {plant: {region: kW}} (grouped bars).

    Regions a plant does not resolve (the lumped head has one) are drawn as one bar of its total.
    """
    plants = list(savings)
    figure, ax = plt.subplots(figsize=(8.5, 4.4))
    x0 = 0.0
    ticks, tick_labels = [], []
    colours = _colours(plants)
    for plant in plants:
        regions = savings[plant]
        total = sum(regions.values())
        xs = x0 + np.arange(len(regions))
        bars = ax.bar(xs, list(regions.values()), color=colours[plant], width=0.7,
                      label=f'{plant}: total {total:.2f} kW')
        for bar, kw in zip(bars, regions.values()):
            share = f'\n{100 * kw / total:.0f} %' if total and len(regions) > 1 else ''
            ax.annotate(f'{kw:.2f}{share}', (bar.get_x() + bar.get_width() / 2, max(kw, 0)),
                        ha='center', va='bottom', fontsize=7)
        ticks += list(xs)
        tick_labels += [f'{r}' for r in regions]
        x0 += len(regions) + 1.0
    ax.set_xticks(ticks)
    ax.set_xticklabels(tick_labels, rotation=30, ha='right', fontsize=8)
    ax.axhline(0.0, color='grey', lw=0.8)
    ax.margins(y=0.15)   # room for the labels above the highest bar
    ax.set_ylabel('saved heat against mechanical (kW, gas side)')
    ax.set_title(title or 'where the heat is saved', fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis='y')
    figure.tight_layout()
    save_figure(figure, path)


def plot_positions(path, time_s, names, positions_k, command_position, full_load=None,
                   target_k=None, title=''):
    """Every position's temperature over a lap (command position bold), coasting shaded."""
    figure, ax = plt.subplots(figsize=(11, 5))
    if full_load is not None:
        _shade_coasting(ax, time_s, full_load)
    cmap = plt.get_cmap('viridis')   # its dark 85 % (the yellow end is unreadable on white)
    for i, (name, row) in enumerate(zip(names, positions_k)):
        bold = name == command_position
        colour = 'tab:red' if bold else cmap(0.85 * i / max(len(names) - 1, 1))
        ax.plot(time_s, row, lw=1.8 if bold else 0.8, color=colour,
                label=name + (' (command)' if bold else ''), zorder=3 if bold else 2)
    if target_k is not None:
        ax.plot(time_s, target_k, 'k--', lw=0.8, label='target')
    ax.set_xlabel('time in lap (s); grey: coasting')
    ax.set_ylabel('temperature (K)')
    ax.set_title(title or 'measurement positions', fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=max(1, len(names) // 8 + 1), loc='center left',
              bbox_to_anchor=(1.0, 0.5))
    figure.tight_layout()
    save_figure(figure, path)


def plot_section(path, u_edges_m, v_edges_m, field_k, axis_labels, title='', marks=()):
    """A temperature field on a section: `field_k` (len(v) - 1, len(u) - 1) on the cell edges.

    NaN cells (not solid: water, gas, outside) are left blank; `marks` = [(u, v, name)] in m.
    """
    figure, ax = plt.subplots(figsize=(8.5, 5.5))
    u, v = 1e3 * np.asarray(u_edges_m), 1e3 * np.asarray(v_edges_m)
    field = np.ma.masked_invalid(np.asarray(field_k, dtype=float))
    mesh = ax.pcolormesh(u, v, field, cmap='inferno', shading='flat')
    for mu, mv, name in marks:
        ax.plot(1e3 * mu, 1e3 * mv, '+', color='tab:cyan', ms=9, mew=1.6)
        ax.annotate(name, (1e3 * mu, 1e3 * mv), xytext=(4, 4), textcoords='offset points',
                    fontsize=7, color='tab:cyan')
    figure.colorbar(mesh, ax=ax, label='temperature (K)', shrink=0.85)
    ax.set_aspect('equal')
    ax.set_facecolor('0.85')
    ax.set_xlabel(f'{axis_labels[0]} (mm)')
    ax.set_ylabel(f'{axis_labels[1]} (mm)')
    ax.set_title(title, fontsize=10)
    figure.tight_layout()
    save_figure(figure, path)
