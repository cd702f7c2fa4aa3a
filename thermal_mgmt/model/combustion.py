"""Combustion side: <alpha_c> and the ACT T_mod as maps of engine speed per load state.

The paper conditions both on engine speed and on full load vs. coasting (part load neglected);
the maps in config are tabulated over speed and interpolated linearly (held flat outside).
"""
import numpy as np


class CombustionModel:
    """Look-up of (<alpha_c> W/(m^2 K), T_mod K) at speed (rpm) and load state, scalar or array."""

    def __init__(self, maps):
        self.speed_rpm = np.asarray(maps.speed_rpm)
        self._full = (np.asarray(maps.full_load_htc_w_m2_k), np.asarray(maps.full_load_act_k))
        self._coast = (np.asarray(maps.coasting_htc_w_m2_k), np.asarray(maps.coasting_act_k))

    def at(self, speed_rpm, full_load):
        """<alpha_c> and T_mod at operating points (arrays of speed and load state)."""
        htc = np.where(full_load, np.interp(speed_rpm, self.speed_rpm, self._full[0]),
                       np.interp(speed_rpm, self.speed_rpm, self._coast[0]))
        act = np.where(full_load, np.interp(speed_rpm, self.speed_rpm, self._full[1]),
                       np.interp(speed_rpm, self.speed_rpm, self._coast[1]))
        return htc, act

    def point(self, speed_rpm, full_load):
        """<alpha_c> and T_mod at one operating point, as floats (the nodes' per-step call)."""
        htc, act = self._full if full_load else self._coast
        return (float(np.interp(speed_rpm, self.speed_rpm, htc)),
                float(np.interp(speed_rpm, self.speed_rpm, act)))
