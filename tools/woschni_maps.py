#!/usr/bin/env python3
"""Derive the combustion maps from a Woschni single-zone cycle and compare them with the config.

    python tools/woschni_maps.py [--config FILE] [--cycles N] [--seed S] [--step DEG] [--plot PNG]

Prints, per load state and speed, the raw Woschni <alpha_c>, the scaled value (one factor per load
state, fitted in log), the config value and their relative difference; the ACT derived vs config;
the scale factors, the speed exponents and the coasting/firing ratio. See docs/model.md,
"Woschni maps".
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from thermal_mgmt.model import woschni  # noqa: E402
from thermal_mgmt.model.params import load_config  # noqa: E402
from thermal_mgmt.paths import default_config_path  # noqa: E402

STATES = (('full_load', 'full load'), ('coasting', 'coasting'))


def compare(maps, config_maps):
    """Per load state: derived and config arrays, scale factor, shape deviation, exponents."""
    speeds = np.asarray(config_maps.speed_rpm)
    out = {}
    for key, _ in STATES:
        htc = getattr(maps, f'{key}_htc_w_m2_k')
        act = getattr(maps, f'{key}_act_k')
        cfg_htc = np.asarray(getattr(config_maps, f'{key}_htc_w_m2_k'))
        cfg_act = np.asarray(getattr(config_maps, f'{key}_act_k'))
        scale = woschni.scale_factor(htc, cfg_htc)
        out[key] = dict(htc=htc, act=act, cfg_htc=cfg_htc, cfg_act=cfg_act, scale=scale,
                        shape=woschni.shape_deviation(htc, cfg_htc), act_rel=act / cfg_act - 1.0,
                        exponent=woschni.speed_exponent(speeds, htc),
                        cfg_exponent=woschni.speed_exponent(speeds, cfg_htc),
                        spread=getattr(maps, f'{key}_spread_w_m2_k'))
    out['ratio'] = maps.coasting_htc_w_m2_k / maps.full_load_htc_w_m2_k
    out['cfg_ratio'] = out['coasting']['cfg_htc'] / out['full_load']['cfg_htc']
    return out


def report(maps, config_maps, result):
    """Print derived against config maps, per load state and speed."""
    speeds = np.asarray(config_maps.speed_rpm)
    geo = woschni.EngineGeometry()
    print(f'Woschni single-zone maps: bore {geo.bore_m * 1e3:.0f} mm, '
          f'stroke {geo.stroke_m * 1e3:.0f} mm, '
          f'CR {geo.compression_ratio:g}, rod ratio {geo.rod_ratio:g}; '
          f'{maps.full_load.htc_w_m2_k.shape[1]} cycles per speed')
    for key, title in STATES:
        r = result[key]
        print(f'\n{title}: scale factor config/raw = {r["scale"]:.3f}; '
              f'speed exponent derived {r["exponent"]:.3f}, '
              f'config {r["cfg_exponent"]:.3f}')
        print(f'{"rpm":>7} {"raw W/m2K":>10} {"scaled":>8} {"config":>8} {"diff":>7} '
              f'{"cyc std":>8} '
              f'{"ACT K":>7} {"config":>7} {"diff":>7}')
        for i, n in enumerate(speeds):
            print(f'{n:7.0f} {r["htc"][i]:10.1f} {r["scale"] * r["htc"][i]:8.1f} '
                  f'{r["cfg_htc"][i]:8.1f} {r["shape"][i]:+7.1%} {r["spread"][i]:8.1f} '
                  f'{r["act"][i]:7.1f} {r["cfg_act"][i]:7.1f} '
                  f'{r["act_rel"][i]:+7.1%}')
        print(f'  shape: max |diff| {np.abs(r["shape"]).max():.1%}; '
              f'ACT: mean {r["act"].mean():.0f} K vs '
              f'{r["cfg_act"].mean():.0f} K ({r["act"].mean() / r["cfg_act"].mean() - 1:+.1%})')
    ratio, cfg_ratio = result['ratio'], result['cfg_ratio']
    print(f'\ncoasting/firing <alpha_c> ratio (raw, no scaling): derived {ratio.mean():.3f} '
          f'({ratio.min():.3f}..{ratio.max():.3f}), config {cfg_ratio.mean():.3f} '
          f'({ratio.mean() / cfg_ratio.mean() - 1:+.1%}); scale factors full/coasting '
          f'{result["full_load"]["scale"]:.3f}/{result["coasting"]["scale"]:.3f}')
    full = maps.full_load
    cov = (full.peak_pressure_pa.std(axis=-1) / full.peak_pressure_pa.mean(axis=-1)).mean()
    print(f'full-load cycle: peak pressure {full.peak_pressure_pa.mean() / 1e5:.0f} bar '
          f'(COV {cov:.1%}), '
          f'peak mean gas temperature {full.temperature_k.max(axis=-1).mean():.0f} K; '
          f'motored peak {maps.coasting.peak_pressure_pa.mean() / 1e5:.1f} bar')


def plot(maps, config_maps, result, path):
    """Write the figure: HTC and ACT over speed, and p_{alpha|n} at three speeds."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    speeds = np.asarray(config_maps.speed_rpm)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    colours = {'full_load': 'tab:red', 'coasting': 'tab:blue'}
    for key, title in STATES:
        r, c = result[key], colours[key]
        axes[0].plot(speeds, r['cfg_htc'], '-', color=c, label=f'{title}: config')
        axes[0].plot(speeds, r['scale'] * r['htc'], 'o', color=c,
                     label=f'{title}: Woschni x {r["scale"]:.2f}')
        axes[0].plot(speeds, r['htc'], ':', color=c, label=f'{title}: Woschni raw')
        axes[1].plot(speeds, r['cfg_act'], '-', color=c, label=f'{title}: config')
        axes[1].plot(speeds, r['act'], 'o', color=c, label=f'{title}: Woschni')
    axes[0].set(xlabel='engine speed / rpm', ylabel='<alpha_c> / W/(m^2 K)',
                title='cycle-mean HTC')
    axes[1].set(xlabel='engine speed / rpm', ylabel='ACT / K', title='ACT = <alpha T_gas>/<alpha>')
    cycle_mean = maps.full_load.cycle_mean_htc_w_m2_k * result['full_load']['scale']
    for i in (0, len(speeds) // 2, len(speeds) - 1):
        axes[2].hist(cycle_mean[i], bins=25, density=True, alpha=0.6, label=f'{speeds[i]:.0f} rpm')
    axes[2].set(xlabel='cycle-mean alpha_c (scaled) / W/(m^2 K)', ylabel='density',
                title='p_{alpha|n}, full load, over cycles')
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    """Derive the maps, print the comparison, optionally plot it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default=str(default_config_path()), help='model params-file')
    parser.add_argument('--cycles', type=int, default=200, help='cycles per speed and load state')
    parser.add_argument('--seed', type=int, default=1967,
                        help='seed of the cycle-to-cycle variation')
    parser.add_argument('--step', type=float, default=0.5, help='crank-angle step, deg')
    parser.add_argument('--plot', metavar='PNG', help='write a comparison figure')
    args = parser.parse_args(argv)
    if args.cycles < 2 or not 0.0 < args.step <= 2.0:
        parser.error('--cycles must be >= 2 and --step in (0, 2] deg')
    config_maps = load_config(args.config).combustion
    maps = woschni.derive_maps(np.asarray(config_maps.speed_rpm), n_cycles=args.cycles,
                               seed=args.seed,
                               step_deg=args.step)
    result = compare(maps, config_maps)
    report(maps, config_maps, result)
    if args.plot:
        plot(maps, config_maps, result, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
