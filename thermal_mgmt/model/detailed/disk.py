"""Where the detailed plant keeps what it derives on disk (the ROM, calibrations, starts).

`$XDG_CACHE_HOME/thermal_mgmt` (default ~/.cache/thermal_mgmt); every entry is written to a
temporary file beside it and renamed into place, so a reader sees the old entry or the new one.
"""
import os
import pathlib

import numpy as np


def cache_dir():
    """The directory of the entries."""
    root = pathlib.Path(os.environ.get('XDG_CACHE_HOME', pathlib.Path.home() / '.cache'))
    return root / 'thermal_mgmt'


def write_npz(path, **arrays):
    """Write an entry atomically; no cache directory (or no space) leaves none: computed again."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f'.{os.getpid()}.tmp.npz')
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass
