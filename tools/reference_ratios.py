"""Write config/detailed_reference_ratios.json, the detailed mechanical calibration's guesses.

    python tools/reference_ratios.py [--check]

For the shipped cases (the default config, detailed plant and lap, the default step, one and two
laps, the config's reference maximum) it runs the calibration (`DetailedStudy.mechanical_ratio`,
the on-disk cache off) to a tenth of its tolerance, so that on another machine the shipped ratio
lands within the tolerance in one run. Run it after an edit of the model or of a config moves
the reference (test/test_detailed_paper.py says so); `--check` only says whether every case's
key is in the file (no lap).
"""
import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

os.environ['THERMAL_MGMT_REFERENCE_CACHE'] = '0'   # a real calibration, not a cached one

LAPS = (1, 2)


def _study(laps):
    from thermal_mgmt.model.detailed.plant import DetailedPlant
    from thermal_mgmt.model.detailed.study import DetailedStudy
    from thermal_mgmt.model.lap import load_lap
    from thermal_mgmt.model.params import load_config
    from thermal_mgmt.paths import default_config_path, default_lap_path
    config = load_config(default_config_path())
    return DetailedStudy(config, load_lap(default_lap_path()), DetailedPlant(config),
                         warmup_laps=laps - 1)


def _calibrate(laps):
    from thermal_mgmt.model.detailed import reference
    from thermal_mgmt.model.detailed.study import REFERENCE_TOLERANCE_K
    study = _study(laps)
    max_k = study.config.control.reference_max_temperature_k
    ratio = study.mechanical_ratio(max_k, tolerance_k=0.1 * REFERENCE_TOLERANCE_K)
    run = study.run('mechanical', ratio=ratio)
    return reference.ratio_key(study, max_k), {
        'lap': os.path.basename(str(study.lap.source)), 'laps': laps,
        'engine': study.plant.params.solver['engine'],
        'max_temperature_k': max_k, 'ratio_kg_s_rpm': ratio,
        'lap_max_k': run.metrics['max_temperature_k'], 'laps_run': study.calibration_laps}


def main(argv=None):
    """Calibrate the shipped cases and write the file (`--check`: only check it); exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='only check the keys (no lap)')
    args = parser.parse_args(argv)
    from thermal_mgmt.model.detailed import reference
    path = reference.ratios_path()
    if args.check:
        entries = json.loads(path.read_text())['ratios'] if path.is_file() else {}
        missing = []
        for laps in LAPS:
            study = _study(laps)
            max_k = study.config.control.reference_max_temperature_k
            if reference.ratio_key(study, max_k) not in entries:
                missing.append(laps)
        if missing:
            print(f'{path}: no ratio for {missing} lap(s): run python tools/reference_ratios.py',
                  file=sys.stderr)
            return 1
        return 0
    with ProcessPoolExecutor(len(LAPS)) as pool:
        found = dict(pool.map(_calibrate, LAPS))
    for entry in found.values():
        print(f"{entry['laps']} lap(s): ratio {entry['ratio_kg_s_rpm']:.9g} kg/s per rpm, lap "
              f"maximum {entry['lap_max_k']:.5f} K ({entry['laps_run']} calibration laps)")
    document = {
        'about': 'first guesses of the detailed mechanical calibration on the shipped cases; '
                 'written by python tools/reference_ratios.py',
        'ratios': dict(sorted(found.items())),
    }
    path.write_text(json.dumps(document, indent=2) + '\n')
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
