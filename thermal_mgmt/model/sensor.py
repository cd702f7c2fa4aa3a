"""The temperature sensor the controllers see: a thermocouple in the head, not the solid itself.

    sensor = Thermocouple(time_constant_s=0.1, noise_sigma_k=0.05, quantisation_k=0.1, seed=1)
    sensor.reset(true_k)                 # at the start of a run: settled at the solid's T_0
    measured_k = sensor.measure(true_k, dt_s)

Three effects, applied in this order each step:
- lag: a first-order element, tau dy/dt = T - y, exact for T held over the step:
  y_{k} = T_k + (y_{k-1} - T_k) exp(-dt / tau). A sheathed type-K thermocouple of 1.5 mm in a
  drilling of the head answers with tau of the order of 0.1 s; 0 (the default) is no lag.
- noise: additive Gaussian, standard deviation `noise_sigma_k`, from a generator seeded by
  `seed` (a run is reproducible); 0 (the default) is none.
- quantisation: the reading rounded to a multiple of `quantisation_k` (an ADC's resolution);
  0 (the default) is none.

All off by default (`ideal`): the reading is the solid's temperature, bit for bit.
"""
import math

import numpy as np

from thermal_mgmt.errors import ConfigError

# name -> (default, what it is); the engine_plant node declares these as `sensor.<name>`
SENSOR_PARAMETERS = {
    'time_constant_s': (0.0, 'first-order lag of the reading, s (0: none)'),
    'noise_sigma_k': (0.0, 'standard deviation of the reading noise, K (0: none)'),
    'quantisation_k': (0.0, 'resolution of the reading, K (0: none)'),
    'seed': (0, 'seed of the noise generator'),
}


class Thermocouple:
    """A first-order sensor with noise and quantisation (see the module docstring)."""

    def __init__(self, time_constant_s=0.0, noise_sigma_k=0.0, quantisation_k=0.0, seed=0):
        for name, value in (('time_constant_s', time_constant_s),
                            ('noise_sigma_k', noise_sigma_k), ('quantisation_k', quantisation_k)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f'sensor {name} {value!r}: must be a finite number >= 0')
        if not (isinstance(seed, int) and seed >= 0):
            raise ConfigError(f'sensor seed {seed!r}: must be an integer >= 0')
        self.time_constant_s = float(time_constant_s)
        self.noise_sigma_k = float(noise_sigma_k)
        self.quantisation_k = float(quantisation_k)
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._state = None

    @property
    def ideal(self):
        """True if the reading is the solid's temperature (no lag, noise nor quantisation)."""
        return not (self.time_constant_s or self.noise_sigma_k or self.quantisation_k)

    def reset(self, true_k=None):
        """Start again: the lag settled at `true_k` (None: at the first reading), same seed."""
        self._state = true_k
        self._rng = np.random.default_rng(self.seed)

    def measure(self, true_k, dt_s):
        """The reading of step k from the solid's T_k (the lag advanced over dt_s)."""
        if self._state is None or self.time_constant_s == 0.0:
            y = float(true_k)
        else:
            y = true_k + (self._state - true_k) * math.exp(-dt_s / self.time_constant_s)
        self._state = y
        if self.noise_sigma_k:
            y += self.noise_sigma_k * float(self._rng.standard_normal())
        if self.quantisation_k:
            y = round(y / self.quantisation_k) * self.quantisation_k
        return y
