"""The detailed plant's mechanical calibrations and starts on disk, keyed by content (as the ROM).

A calibration (`DetailedStudy.mechanical_ratio`: the mechanical pump's ratio whose lap maximum at
the command position is a given K) costs several detailed laps, the start at m_0 (`DetailedPlant.
start`) a boundary evaluation at every step of the lap, and their results (the ratio and the run
at it; the start's state) follow from their inputs alone: the model's code, the model and
detailed parameters, the lap, the step, the laps, the command position and the maximum. The key
hashes all of them, the code as the source text of the `thermal_mgmt.model` package, so an edit
of the model or of a config makes a new entry and never reads a stale one. The entries live next
to the ROM's (`$XDG_CACHE_HOME/thermal_mgmt`, default ~/.cache); THERMAL_MGMT_REFERENCE_CACHE=0
turns the cache off, a damaged entry is computed again. A calibration holds its entry's lock
(`exclusive`) while it runs, so a second process that asks for the same one waits and reads it
instead of running the same laps beside it.

A calibration's first guess on the shipped cases (`RATIOS_FILE` in config/, written by
`python tools/reference_ratios.py`) is the ratio it found there: keyed like an entry but without
the code, so a model edit still starts next to the root, and the laps confirm it (one run when
it is still within the tolerance, the search from it when not).
"""

import contextlib
import fcntl
import hashlib
import json

import numpy as np

from thermal_mgmt.model.disk import (
    cache_dir,
    content_key,
    enabled,
    write_npz,
)

CACHE_VERSION = 1
RATIOS_FILE = 'detailed_reference_ratios.json'


def key(study, max_temperature_k):
    """The calibration's key: a hash of everything its result depends on."""
    return _key(study, 'reference', study.laps, float(max_temperature_k))


def ratio_key(study, max_temperature_k):
    """The key of a shipped first guess: `key` without the model's code."""
    return _key(study, 'ratio', study.laps, float(max_temperature_k), code=False)


def ratios_path():
    """The shipped first guesses (config/RATIOS_FILE)."""
    from thermal_mgmt.paths import config_dir
    return config_dir() / RATIOS_FILE


def shipped_ratio(study, max_temperature_k):
    """The ratio found on this case when the ratios were written, or None."""
    try:
        entries = json.loads(ratios_path().read_text())['ratios']
    except (OSError, ValueError, KeyError, TypeError):
        return None   # no file, or a damaged one: the steady-state guess
    entry = entries.get(ratio_key(study, max_temperature_k)) if isinstance(entries, dict) else None
    ratio = entry.get('ratio_kg_s_rpm') if isinstance(entry, dict) else None
    return float(ratio) if isinstance(ratio, (int, float)) and ratio > 0 else None


def _key(study, kind, *extra, code=True):
    plant = study.plant
    # what the plant is: the detailed plant's parameters, or an FMU's file content
    path = getattr(plant, 'path', None)
    facts = getattr(plant, 'params', None) or (
        hashlib.sha256(open(path, 'rb').read()).hexdigest() if path else plant.kind)
    return content_key(f'{CACHE_VERSION} {kind}', study.config, facts, plant.command_position,
                       study.lap.time_s, study.lap.speed_rpm, study.lap.full_load,
                       float(study.dt_s), *extra, code=code)


def _path(entry_key, kind='reference'):
    return cache_dir() / f'{kind}-{entry_key}.npz'


def load_start(study):
    """The plant's start at m_0 (a `get_state` value) on the study's lap and step, or None."""
    path = _path(_key(study, 'start'), 'start')
    if not enabled() or not path.is_file():
        return None
    try:
        with np.load(path) as data:
            parts = [data[f'part_{i}'] for i in range(int(data['parts']))]
    except (OSError, ValueError, KeyError):
        return None
    # the state is the plant's own (opaque) tuple: arrays, and numbers stored as 0-d arrays
    return tuple(float(p) if p.ndim == 0 else p.copy() for p in parts)


def store_start(study, state):
    """Write the start (`get_state` value) of `load_start`."""
    if enabled():
        parts = {f'part_{i}': np.asarray(p, dtype=float) for i, p in enumerate(state)}
        write_npz(_path(_key(study, 'start'), 'start'), parts=np.int64(len(state)), **parts)


@contextlib.contextmanager
def exclusive(study, max_temperature_k):
    """The calibration's lock, held for the block (no lock where the cache is off or unwritable).

    An advisory `flock` on a file beside the entry: the kernel drops it when its holder exits,
    so a killed calibration never leaves the next one waiting.
    """
    lock = None
    if enabled():
        path = _path(key(study, max_temperature_k)).with_suffix('.lock')
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            lock = open(path, 'a')
        except OSError:
            lock = None
    if lock is None:
        yield
        return
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def load(study, max_temperature_k):
    """(ratio, PlantRun) of a cached calibration, or None."""
    from thermal_mgmt.model.plant_loop import PlantRun

    if not enabled():
        return None
    path = _path(key(study, max_temperature_k))
    if not path.is_file():
        return None
    try:
        with np.load(path) as data:
            facts = json.loads(str(data['facts']))
            series = {name: data[f'series_{name}'] for name in facts['series']}
            run = PlantRun(data['time_s'], series, facts['metrics'], facts['positions'],
                           data['position_series_k'], data['region_heat_flow_w'],
                           boiling=facts.get('boiling'), lap_change_k=facts['lap_change_k'])
            return float(data['ratio']), run
    except (OSError, ValueError, KeyError):
        return None   # a damaged entry: calibrate again (and overwrite it)


def store(study, max_temperature_k, ratio, run):
    """Write a calibration (atomically: a reader sees the old entry or the new one)."""
    if not enabled():
        return
    path = _path(key(study, max_temperature_k))
    facts = {'metrics': run.metrics, 'positions': run.positions, 'boiling': run.boiling,
             'lap_change_k': run.lap_change_k, 'series': sorted(run.series)}
    write_npz(path, ratio=np.float64(ratio), time_s=run.time_s,
           position_series_k=run.position_series_k, region_heat_flow_w=run.region_heat_flow_w,
           facts=np.array(json.dumps(facts)),
           **{f'series_{name}': np.asarray(values) for name, values in run.series.items()})
