"""The lumped plant's mechanical ratio at the reference maximum, computed once per content.

`calibrated_ratio` is what the graph's mechanical pump runs with: the speed-to-flow ratio whose
lap maximum is `control.reference_max_temperature_k` (`Simulator.reference_ratio`, a root
search of some thirty laps with the compiled kernel, a second or more from a fresh process). It
follows from the model's code, its parameters, the lap, the step and the laps alone, so it is
kept on disk under a key of all of them (`model.disk`): the next run with the same inputs reads
it without loading the kernel; any edit makes a new entry. THERMAL_MGMT_REFERENCE_CACHE=0
turns the cache off, as for the detailed plant's calibrations.
"""
import numpy as np

from thermal_mgmt.model.disk import cache_dir, content_key, enabled, write_npz

CACHE_VERSION = 1


def _path(config, lap, laps):
    key = content_key(f'{CACHE_VERSION} lumped-ratio', config, lap.time_s, lap.speed_rpm,
                      lap.full_load, float(config.control.period_s), laps)
    return cache_dir() / f'ratio-{key}.npz'


def calibrated_ratio(config, lap, laps=None):
    """The mechanical ratio (kg/s per rpm) whose lap maximum is reference_max_temperature_k."""
    path = _path(config, lap, laps) if enabled() else None
    if path is not None and path.is_file():
        try:
            with np.load(path) as data:
                return float(data['ratio'])
        except (OSError, ValueError, KeyError):
            pass   # a damaged entry: computed again and overwritten
    from thermal_mgmt.model.simulate import Simulator  # the compiled kernel: seconds to load
    ratio = float(Simulator(config, lap, config.control.period_s, laps).reference_ratio())
    if path is not None:
        write_npz(path, ratio=np.float64(ratio))
    return ratio
