"""Write docs/detailed_findings.md: the paper's section-4 figures on the shipped detailed plant.

    .venv/bin/python tools/detailed_findings.py [--out docs/detailed_findings.md] [--json FILE]

Runs `studies.paper_figures.paper_figures` (the detailed plant from config/detailed.yaml, its ROM,
one warm-up lap; the lumped model on the same lap), the steady calibration figures and their
boiling-capped variant, and writes the page with the paper's figure beside each (the same
figures test/test_detailed_paper.py asserts). The page records the machine, date and commit it
was made on: it is generated, not typed.
"""
import argparse
import datetime
import json
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

from thermal_mgmt.model.detailed import boiling, calibration
from thermal_mgmt.model.detailed.plant import DetailedPlant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path
from thermal_mgmt.studies.paper_figures import (
    HIGH_TARGET_K,
    LOW_TARGET_K,
    NEAR_CHAMBER,
    paper_figures,
)

ROOT = Path(__file__).resolve().parents[1]


def capped_figures(config, lap):
    """Steady range ends and heat of the boiling-capped variant (full model)."""
    plant = DetailedPlant(config, detailed=DetailedPlant(config).params.with_engine('full'))
    speed, full = lap.steps(calibration.LAP_SAMPLE_S)
    out = {}
    for flow in (config.pump.min_flow_kg_s, config.pump.max_flow_kg_s):
        plant.steady_start(flow, speed, full)
        single = plant.temperature_k
        state, share, heat = boiling.capped_steady(plant, flow, speed, full)
        out[f'{flow:g}'] = {
            'single_phase_k': single,
            'capped_k': float((plant.system.positions @ state)[plant._command]),
            'held_share': share, 'heat_kw': heat / 1e3}
    return out


def volumes_figures(config, lap, plant):
    """The `volumes` water model (coolant heat capacity and transit): its headline figures."""
    from thermal_mgmt.model.detailed.study import DetailedStudy

    params = plant.params.with_values({('water', 'temperature_model'): 'volumes'})
    variant = DetailedPlant(config, detailed=params)
    study = DetailedStudy(config, lap, variant)
    ratio = study.mechanical_ratio(config.control.reference_max_temperature_k)
    reference = study.run('mechanical', ratio=ratio)
    low = study.run('pid', target_k=LOW_TARGET_K)
    high = study.run('pid', target_k=HIGH_TARGET_K)
    water_kg = variant.boundary.coolant_mass_kg
    return {
        'feasible_range_k': high.metrics['mean_temperature_k'] - low.metrics['mean_temperature_k'],
        'saving_kw': reference.metrics['mean_heat_flow_kw'] - high.metrics['mean_heat_flow_kw'],
        'top_std_above_reference_k': (high.metrics['std_temperature_k']
                                      - reference.metrics['std_temperature_k']),
        'coolant_in_jackets_kg': float(water_kg),
        'transit_at_min_flow_s': float(water_kg / config.pump.min_flow_kg_s),
    }


def rows(f, steady, capped, volumes):
    """(figure, paper, this model, lumped) rows of the page."""
    top_above = f['std_by_target_k'][HIGH_TARGET_K] - f['reference_std_k']
    best_below = f['reference_std_k'] - min(f['std_by_target_k'].values())
    lumped_top = (f['lumped_std_by_target_k'][HIGH_TARGET_K]
                  - f['lumped_reference_std_k'])
    near = min(f['correlation_with_command'][n] for n in NEAR_CHAMBER)
    return [
        ('mechanical reference: lap maximum at Indy 1', '407 K',
         f"{f['reference_max_k']:.2f} K", '407 K'),
        ('feasible range (PID at both flow limits)', '130 K, top ~510 K',
         f"{f['feasible_range_k']:.1f} K ({f['feasible_low_k']:.1f}..{f['feasible_high_k']:.1f})",
         f"{f['lumped_feasible_range_k']:.1f} K"),
        ('heat saving at the highest target', '8 kW, 15 %',
         f"{f['saving_kw']:.2f} kW, {100 * f['saving_share']:.1f} %",
         f"{f['lumped_saving_kw']:.2f} kW"),
        ('where: ports + liners / deck / valves and seats', '75 % / 12.5 % / 12.5 %',
         f"{100 * f['saving_share_ports_liners']:.1f} % / {100 * f['saving_share_deck']:.1f} % / "
         f"{100 * f['saving_share_valves_seats']:.1f} %", '-'),
        ('best std below the mechanical pump', '6 K', f'{best_below:.2f} K', '-'),
        ('std at the highest target above the mechanical pump', '6 K', f'{top_above:.2f} K',
         f'{lumped_top:.2f} K'),
        ('std slope over 400..440 K', 'below the lumped', f"{f['std_slope']:.3f} K/K",
         f"{f['lumped_std_slope']:.3f} K/K"),
        ('near-chamber positions: lowest correlation with Indy 1', '>= 0.9 (similar)',
         f'{near:.3f}', '-'),
        ('FF vs FF + PID std gap (420 K)', 'larger than lumped', f"{f['ff_gap_k']:.2f} K",
         f"{f['lumped_ff_gap_k']:.2f} K"),
        ('saving under coasting (highest target)', 'below 4 kW',
         f"{f['coasting_saving_kw']:.2f} kW", '-'),
        ('saving in re-acceleration (FF + PID, 420 K)', 'about 2 kW',
         f"{f['reacceleration_saving_kw']:.2f} kW", '-'),
        ('heat to the water, mechanical reference', '~53 kW',
         f"{f['heat_to_water_reference_kw']:.1f} kW", '-'),
        ('wetted area above saturation, highest target (max over the lap)', '-',
         f"{100 * f['boiling_at_high']['wetted_share_above_saturation_max']:.0f} %, largest "
         f"superheat {f['boiling_at_high']['max_wall_superheat_k']:.0f} K", '-'),
        ('steady (calibration figures): range, saving', '130 K, 8 kW',
         f"{steady['feasible_range_k']:.1f} K, {steady['saving_kw']:.2f} kW", '-'),
        ('boiling-capped steady state: Indy 1 at 0.25 / 4.5 kg/s', '-',
         f"{capped['0.25']['capped_k']:.1f} / {capped['4.5']['capped_k']:.1f} K (single phase "
         f"{capped['0.25']['single_phase_k']:.1f} / {capped['4.5']['single_phase_k']:.1f} K)",
         '-'),
        ('coolant heat capacity and transit (`volumes`): range, saving, top std above ref.',
         '-', f"{volumes['feasible_range_k']:.1f} K, {volumes['saving_kw']:.2f} kW, "
         f"{volumes['top_std_above_reference_k']:.2f} K ({volumes['coolant_in_jackets_kg']:.2f} "
         f"kg in the jackets, {volumes['transit_at_min_flow_s']:.1f} s at the minimum flow)",
         '-'),
    ]


def main():
    """Compute and write."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default=str(ROOT / 'docs' / 'detailed_findings.md'))
    parser.add_argument('--json', help='also write the figures as JSON here')
    args = parser.parse_args()
    config = load_config(default_config_path())
    lap = load_lap(default_lap_path())
    plant = DetailedPlant(config)
    f = paper_figures(config, lap, plant)
    steady = calibration.steady_figures(
        DetailedPlant(config, detailed=plant.params.with_engine('full')), lap,
        config.control.reference_max_temperature_k)
    capped = capped_figures(config, lap)
    volumes = volumes_figures(config, lap, plant)
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                            text=True, cwd=ROOT).stdout.strip()
    lines = [
        '<!-- generated by tools/detailed_findings.py: do not edit -->',
        '# The paper\'s detailed-model findings on the shipped plant',
        '',
        f'Generated by `python tools/detailed_findings.py` on {platform.node()} '
        f'({platform.machine()}, {datetime.date.today().isoformat()}, commit {commit}). '
        'The same figures are asserted by test/test_detailed_paper.py; the model and its '
        'calibration: [detailed_model.md](detailed_model.md).',
        '',
        '| figure | paper | detailed plant | lumped model |',
        '|---|---|---|---|',
    ]
    lines += [f'| {a} | {b} | {c} | {d} |' for a, b, c, d in rows(f, steady, capped, volumes)]
    Path(args.out).write_text('\n'.join(lines) + '\n')
    if args.json:
        def plain(value):
            if isinstance(value, dict):
                return {str(k): plain(v) for k, v in value.items()}
            return float(value) if isinstance(value, (np.floating, float)) else value
        Path(args.json).write_text(json.dumps(
            {'findings': plain(f), 'steady': steady, 'capped': capped, 'volumes': volumes},
            indent=2))
    print(f'written: {args.out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
