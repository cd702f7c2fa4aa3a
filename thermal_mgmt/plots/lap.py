"""Lap time-series figure: head and water temperature, flow, heat flow; coasting shaded.

Used by `simulate --plot` and by `plot BAG` (series from a bag), so a simulated lap and a
recorded one look the same.
"""
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _shade_coasting(ax, time_s, full_load):
    coasting = ~np.asarray(full_load, dtype=bool)
    edges = np.flatnonzero(np.diff(np.r_[0, coasting.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(time_s[start], time_s[min(stop, len(time_s) - 1)], color='0.9', lw=0)


_EVENT_COLOURS = {'switch': 'tab:purple', 'watchdog': 'tab:red'}


def _mark(axes, events, prefix, style):
    """Vertical lines at (time_s, text[, kind]) events, annotated on the top panel."""
    for event in events:
        t, text = event[0], event[1]
        colour = _EVENT_COLOURS.get(event[2] if len(event) > 2 else 'switch', 'tab:purple')
        for ax in axes:
            ax.axvline(t, color=colour, lw=0.8, ls=style)
        axes[0].annotate(prefix + text, (t, 1.0), xycoords=('data', 'axes fraction'),
                         rotation=90, va='top', ha='right', fontsize=7, color=colour)


def _plot_positions(ax, time_s, series):
    if 'full_load' in series:
        _shade_coasting(ax, time_s, series['full_load'])
    names = list(series['positions_k'])
    cmap = plt.get_cmap('viridis')
    for i, name in enumerate(names):
        ax.plot(time_s, series['positions_k'][name], lw=0.8, label=name,
                color=cmap(0.85 * i / max(len(names) - 1, 1)))
    ax.grid(alpha=0.3)
    ax.legend(loc='center left', bbox_to_anchor=(1.0, 0.5), fontsize=7,
              ncol=_legend_columns(len(names)))


def _legend_columns(positions):
    return max(1, positions // 10 + 1)


def plot_lap_series(path, time_s, series, reference=None, reference_time_s=None, title='',
                    label='run', reference_label='reference', events=(), reference_events=()):
    """Write a PNG of one lap. `series`/`reference` map SERIES keys to arrays (K, W, kg/s).

    `events` and `reference_events` are sequences of (time_s, text[, kind]) marks, kind
    'switch' (purple) or 'watchdog' (red): the run's solid, the reference's dashed.
    A resolved plant's `series['positions_k']` ({position: K}) gets a panel of its own below
    the head temperature.
    """
    panels = [
        ('temperature_k', 'cylinder head [K]', 1.0),
        ('water_temperature_k', 'water [K]', 1.0),
        ('flow_kg_s', 'water flow [kg/s]', 1.0),
        ('heat_flow_w', 'heat to water [kW]', 1e-3),
    ]
    if 'positions_k' in series:
        panels.insert(1, ('positions_k', 'positions [K]', 1.0))
    height_in = 2.25 * len(panels)
    fig, axes = plt.subplots(len(panels), 1, figsize=(11, height_in), sharex=True)
    # fixed margins (inches), not a layout engine's, whose passes cost more than the drawing;
    # a resolved plant's position legend sits right of its panel
    right_in = 0.3 + 1.35 * _legend_columns(len(series['positions_k'])) \
        if 'positions_k' in series else 0.2
    fig.subplots_adjust(left=0.8 / 11, right=1 - right_in / 11,
                        bottom=0.55 / height_in, top=1 - 0.35 / height_in, hspace=0.12)
    ref_t = time_s if reference_time_s is None else reference_time_s
    for ax, (key, ylabel, scale) in zip(axes, panels):
        if key == 'positions_k':
            _plot_positions(ax, time_s, series)
            ax.set_ylabel(ylabel)
            continue
        if 'full_load' in series:
            _shade_coasting(ax, time_s, series['full_load'])
        if reference is not None and key in reference:
            ax.plot(ref_t, np.asarray(reference[key]) * scale, color='tab:gray', lw=1.0,
                    label=reference_label)
        if key in series:
            ax.plot(time_s, np.asarray(series[key]) * scale, color='tab:red', lw=1.2, label=label)
        if key == 'temperature_k' and 'target_k' in series:
            ax.plot(time_s, series['target_k'], color='k', ls='--', lw=0.8, label='target')
        if key == 'flow_kg_s' and 'command_kg_s' in series:
            ax.plot(time_s, series['command_kg_s'], color='tab:blue', lw=0.6, alpha=0.6,
                    label='command')
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    _mark(axes, events, '', '-')
    if reference is not None:
        _mark(axes, reference_events, 'reference ', '--')
    axes[0].legend(loc='upper right', fontsize=8, ncol=4)
    axes[[key for key, _, _ in panels].index('flow_kg_s')].legend(loc='upper right', fontsize=8,
                                                                 ncol=3)
    axes[-1].set_xlabel('time in lap [s] (grey: coasting)')
    if title:
        axes[0].set_title(title)
    fig.savefig(path, format='png', dpi=110)
    plt.close(fig)
