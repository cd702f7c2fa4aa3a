"""Race laps: engine speed and load state over time.

File format (CSV, UTF-8): an optional `#` comment block, then the header `time_s,speed_rpm,load`,
then one row per sample. `time_s` starts at 0 and increases strictly; the last time is the lap
duration (the lap repeats, so the last row should match the first). `speed_rpm` is finite and > 0.
`load` is `full_load` or `coasting`. Speed is interpolated linearly; the load state holds from its
row until the next row.
"""
import csv
import math
from dataclasses import dataclass

import numpy as np

from thermal_mgmt.errors import ConfigError

HEADER = ('time_s', 'speed_rpm', 'load')
LOAD_STATES = {'full_load': True, 'coasting': False}


@dataclass(frozen=True)
class Lap:
    """A lap as arrays; `full_load` is boolean. Repeats with period `duration_s`."""

    time_s: np.ndarray
    speed_rpm: np.ndarray
    full_load: np.ndarray
    source: str = '<array>'

    @property
    def duration_s(self):
        """The lap period, s."""
        return float(self.time_s[-1])

    def sample(self, time_s):
        """(speed rpm, full_load bool) at times (array or scalar), wrapping over laps."""
        t = np.mod(np.asarray(time_s, dtype=float), self.duration_s)
        speed = np.interp(t, self.time_s, self.speed_rpm)
        index = np.searchsorted(self.time_s, t, side='right') - 1
        return speed, self.full_load[np.clip(index, 0, len(self.time_s) - 1)]

    def step_samples(self, steps, dt_s):
        """(speed rpm, full_load bool) of control steps `steps` (array or scalar) at step dt.

        Periodic by step index: step k of any lap is step k mod n of the first, bit for bit
        (k * dt mod the duration rounds differently from lap to lap, and drifts on long runs).
        """
        return self.sample(np.mod(steps, steps_per_lap(self, dt_s)) * dt_s)

    def steps(self, dt_s, laps=1):
        """Per-step (speed, full_load) of `laps` laps at step dt (steps = round(duration / dt))."""
        return self.step_samples(np.arange(steps_per_lap(self, dt_s) * laps), dt_s)


def steps_per_lap(lap, dt_s):
    """Number of control steps in one lap; the lap must be a whole number of steps."""
    n = round(lap.duration_s / dt_s)
    if n < 2 or abs(n * dt_s - lap.duration_s) > 1e-6 * lap.duration_s:
        raise ConfigError(f'{lap.source}: lap duration {lap.duration_s} s is not a whole number '
                          f'of {dt_s} s steps')
    return n


def load_lap(path):
    """Read and validate a lap CSV; ConfigError names file, line and column of a problem."""
    try:
        with open(path, encoding='utf-8', newline='') as stream:
            lines = stream.read().splitlines()
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read lap file ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise ConfigError(f'{path}: not a UTF-8 text lap file') from None
    rows = [(number, line) for number, line in enumerate(lines, 1)
            if line.strip() and not line.lstrip().startswith('#')]
    if not rows:
        raise ConfigError(f'{path}: empty lap file (expected header {",".join(HEADER)})')
    header_line, header = rows[0][0], next(csv.reader([rows[0][1]]))
    if tuple(h.strip() for h in header) != HEADER:
        raise ConfigError(f'{path}:{header_line}: header must be "{",".join(HEADER)}", '
                          f'got "{rows[0][1].strip()}"')
    times, speeds, loads = [], [], []
    for number, line in rows[1:]:
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) != 3:
            raise ConfigError(f'{path}:{number}: expected 3 columns ({",".join(HEADER)}), '
                              f'got {len(cells)}')
        for column, (name, cell) in enumerate(zip(HEADER[:2], cells[:2]), 1):
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ConfigError(f'{path}:{number}: column {column} ({name}): "{cell}" is not '
                                  'a finite number')
        t, n = float(cells[0]), float(cells[1])
        if n <= 0:
            raise ConfigError(f'{path}:{number}: column 2 (speed_rpm): "{cells[1]}" must be > 0')
        if cells[2] not in LOAD_STATES:
            raise ConfigError(f'{path}:{number}: column 3 (load): "{cells[2]}" is not a load '
                              'state '
                              f'(allowed: {", ".join(LOAD_STATES)})')
        if times and t <= times[-1]:
            raise ConfigError(f'{path}:{number}: column 1 (time_s): {t} does not increase '
                              f'(previous {times[-1]})')
        if not times and t != 0:
            raise ConfigError(f'{path}:{number}: column 1 (time_s): the lap must start at 0, '
                              f'got {t}')
        times.append(t)
        speeds.append(n)
        loads.append(LOAD_STATES[cells[2]])
    if len(times) < 2:
        raise ConfigError(f'{path}: a lap needs at least 2 samples')
    return Lap(np.array(times), np.array(speeds), np.array(loads, dtype=bool), source=str(path))


def write_lap(path, lap, comment=''):
    """Write a lap in the format `load_lap` reads."""
    with open(path, 'w', encoding='utf-8') as stream:
        for line in comment.splitlines():
            stream.write(f'# {line}\n')
        stream.write(','.join(HEADER) + '\n')
        for t, n, full in zip(lap.time_s, lap.speed_rpm, lap.full_load):
            stream.write(f'{t:.3f},{n:.1f},{"full_load" if full else "coasting"}\n')
