"""Combustion-side maps from first principles: a single-zone cycle with the Woschni (1967) HTC.

The paper (section "Simplified thermal model") takes <alpha_c>(t) = int A p_{alpha|n(t)}(A) dA,
the mean of the conditional density of the combustion-side HTC given engine speed and load
state, and the ACT T_mod = <alpha_c T_gas> / <alpha_c>, both from the Woschni model and indicated
pressure traces with their cycle-to-cycle variation. Without the paper's indication data, this
module produces those traces with a simple single-zone model of a turbocharged SI race engine:

* closed part (IVC .. EVO): first law for one ideal-gas zone over crank angle, Wiebe heat release,
  Woschni wall heat loss, gamma(T) linear; a motored twin (no heat release) runs alongside and
  gives the motored pressure of Woschni's combustion term;
* gas exchange: blowdown from EVO to BDC (pressure blended to the exhaust back pressure,
  isentropic temperature), exhaust stroke at the exhaust back pressure, intake stroke at the intake
  pressure and the mixed charge temperature (fresh charge + residual gas, iterated to a fixed
  point);
* coasting (fuel cut): the same engine motored, throttled intake, no heat release;
* cycle-to-cycle variation: per cycle a random Wiebe start and duration (firing) and a random
  trapped charge (both states), drawn from a seeded ``numpy.random.Generator``.

Per cycle i the cycle-mean HTC a_i = mean_theta h_i(theta) (crank angle is time at constant
speed) is one realisation A of p_{alpha|n}; <alpha_c> = mean_i a_i and
ACT = mean_i mean_theta(h_i T_i) / <alpha_c>. Pure numpy, SI units (angles in degrees, 0 = firing
TDC, cycle -360 .. 360).
"""
from dataclasses import dataclass

import numpy as np

GAS_CONSTANT_J_KG_K = 287.0
C1_GAS_EXCHANGE = 6.18            # Woschni C1 during gas exchange (-)
C1_COMPRESSION_EXPANSION = 2.28   # Woschni C1 during compression, combustion, expansion (-)
C2_COMBUSTION_M_S_K = 3.24e-3     # Woschni C2, combustion term, m/(s K)


@dataclass(frozen=True)
class EngineGeometry:
    """Slider-crank geometry of one cylinder (flat head and piston crown)."""

    bore_m: float = 0.086
    stroke_m: float = 0.080
    compression_ratio: float = 11.0
    rod_ratio: float = 0.30          # crank radius / con-rod length (lambda)

    @property
    def piston_area_m2(self) -> float:
        """Piston crown area, m^2."""
        return np.pi * self.bore_m ** 2 / 4.0

    @property
    def displacement_m3(self) -> float:
        """Swept volume V_d, m^3."""
        return self.piston_area_m2 * self.stroke_m

    @property
    def clearance_m3(self) -> float:
        """Clearance volume V_c = V_d / (CR - 1), m^3."""
        return self.displacement_m3 / (self.compression_ratio - 1.0)

    def volume_m3(self, theta_deg):
        """Cylinder volume at crank angle theta (0 = TDC)."""
        crank_m = self.stroke_m / 2.0
        rod_m = crank_m / self.rod_ratio
        theta = np.radians(theta_deg)
        travel_m = (rod_m + crank_m - crank_m * np.cos(theta)
                    - np.sqrt(rod_m ** 2 - (crank_m * np.sin(theta)) ** 2))
        return self.clearance_m3 + self.piston_area_m2 * travel_m

    def dvolume_m3_deg(self, theta_deg):
        """dV/dtheta per crank-angle degree."""
        crank_m = self.stroke_m / 2.0
        rod_m = crank_m / self.rod_ratio
        theta = np.radians(theta_deg)
        root = np.sqrt(rod_m ** 2 - (crank_m * np.sin(theta)) ** 2)
        dv_rad = (self.piston_area_m2 * crank_m * np.sin(theta)
                  * (1.0 + crank_m * np.cos(theta) / root))
        return dv_rad * np.pi / 180.0

    def wall_area_m2(self, theta_deg):
        """Head + piston crown + exposed liner of a cylinder of volume V: pi B^2/2 + 4 V / B."""
        return 2.0 * self.piston_area_m2 + 4.0 * self.volume_m3(theta_deg) / self.bore_m

    def mean_piston_speed_m_s(self, speed_rpm):
        """c_m = 2 stroke n, m/s."""
        return 2.0 * self.stroke_m * np.asarray(speed_rpm, dtype=float) / 60.0


@dataclass(frozen=True)
class LoadState:
    """Operating conditions of one load state; ``firing=False`` is the motored (coasting) cycle."""

    name: str
    firing: bool
    intake_pressure_pa: float
    intake_temperature_k: float
    exhaust_pressure_pa: float
    wall_temperature_k: float = 450.0
    charge_heating_k: float = 10.0          # fresh charge heated by the intake port and liner
    lambda_air: float = 0.9                 # air-fuel equivalence (rich full load, knock/cooling)
    stoich_afr: float = 14.6
    lower_heating_value_j_kg: float = 43.0e6
    combustion_efficiency: float = 0.89     # rich: CO and H2 left (Heywood fig. 4-22 at phi = 1.1)
    wiebe_start_deg: float = -12.0          # start of heat release (after spark and delay)
    wiebe_duration_deg: float = 55.0        # 0-100 % burn; CA50 about 16 deg ATDC (knock-limited)
    wiebe_a: float = 5.0
    wiebe_m: float = 2.0
    start_sigma_deg: float = 2.0            # cycle-to-cycle variation (1 sigma)
    duration_sigma_deg: float = 4.0
    charge_cov: float = 0.01                # trapped-charge variation (1 sigma, relative)
    ivc_deg: float = -140.0                 # inlet valve closing, 40 deg ABDC (race cam)
    evo_deg: float = 120.0                  # exhaust valve opening, 60 deg BBDC: start of blowdown


def full_load_state() -> LoadState:
    """Full load: 2.5 bar absolute boost, intercooled charge, back pressure equal to the boost."""
    return LoadState(name='full_load', firing=True, intake_pressure_pa=2.5e5,
                     intake_temperature_k=320.0,
                     exhaust_pressure_pa=2.5e5)


def coasting_state() -> LoadState:
    """Coasting (fuel cut, throttle closed): 0.4 bar manifold, motored, atmospheric exhaust."""
    return LoadState(name='coasting', firing=False, intake_pressure_pa=0.4e5,
                     intake_temperature_k=305.0,
                     exhaust_pressure_pa=1.05e5)


def gamma_of_temperature(temperature_k):
    """Ratio of specific heats, linear in T (Gatowski et al. 1984 fit): 1.392 - 8.13e-5 T."""
    return 1.392 - 8.13e-5 * np.asarray(temperature_k)


def woschni_htc_w_m2_k(bore_m, pressure_pa, temperature_k, velocity_m_s):
    """Woschni (1967): h = 3.26 B^-0.2 p^0.8 T^-0.55 w^0.8 (B in m, p in kPa, T in K, w in m/s)."""
    return (3.26 * bore_m ** -0.2 * (np.asarray(pressure_pa) / 1e3) ** 0.8
            * np.asarray(temperature_k) ** -0.55 * np.asarray(velocity_m_s) ** 0.8)


def woschni_velocity_m_s(c1, mean_piston_speed_m_s, pressure_pa=0.0, motored_pressure_pa=0.0,
                         displacement_m3=0.0, reference_temperature_k=1.0,
                         reference_pressure_pa=1.0, reference_volume_m3=1.0, c2_m_s_k=0.0):
    """Woschni's gas velocity w = C1 c_m + C2 V_d T_r / (p_r V_r) (p - p_mot), reference at IVC."""
    combustion = (c2_m_s_k * displacement_m3 * reference_temperature_k
                  / (reference_pressure_pa * reference_volume_m3)
                  * np.maximum(np.asarray(pressure_pa) - motored_pressure_pa, 0.0))
    return c1 * np.asarray(mean_piston_speed_m_s) + combustion


def wiebe_fraction(theta_deg, start_deg, duration_deg, a=5.0, m=2.0):
    """Wiebe mass fraction burned x_b(theta), 0 before the start."""
    phase = np.clip((np.asarray(theta_deg) - start_deg) / duration_deg, 0.0, None)
    return 1.0 - np.exp(-a * phase ** (m + 1.0))


def wiebe_rate_per_deg(theta_deg, start_deg, duration_deg, a=5.0, m=2.0):
    """dx_b/dtheta per degree."""
    phase = np.clip((np.asarray(theta_deg) - start_deg) / duration_deg, 0.0, None)
    return a * (m + 1.0) / duration_deg * phase ** m * np.exp(-a * phase ** (m + 1.0))


@dataclass
class CycleEnsemble:
    """Crank-angle traces of an ensemble of cycles, shape (speeds, cycles, angles)."""

    speed_rpm: np.ndarray
    theta_deg: np.ndarray
    pressure_pa: np.ndarray
    motored_pressure_pa: np.ndarray
    temperature_k: np.ndarray
    htc_w_m2_k: np.ndarray
    heat_release_j: np.ndarray          # total heat released per cycle, shape (speeds, cycles)

    @property
    def cycle_mean_htc_w_m2_k(self) -> np.ndarray:
        """Realisations A of p_{alpha|n}: time mean of h per cycle, shape (speeds, cycles)."""
        return self.htc_w_m2_k.mean(axis=-1)

    @property
    def mean_htc_w_m2_k(self) -> np.ndarray:
        """<alpha_c> per speed: mean over cycles of the cycle-mean HTC."""
        return self.cycle_mean_htc_w_m2_k.mean(axis=-1)

    @property
    def act_k(self) -> np.ndarray:
        """ACT T_mod = <h T_gas> / <h> per speed."""
        return (self.htc_w_m2_k * self.temperature_k).mean(axis=(-2, -1)) / self.mean_htc_w_m2_k

    @property
    def peak_pressure_pa(self) -> np.ndarray:
        """Peak cylinder pressure of every cycle, Pa."""
        return self.pressure_pa.max(axis=-1)


def _closed_rhs(theta_deg, temperature_k, motored_temperature_k, mass_kg, geometry, state,
                omega_deg_s,
                mean_piston_speed_m_s, heat_j, start_deg, duration_deg, reference):
    """dT/dtheta of the fired zone and its motored twin (closed valves)."""
    volume_m3 = geometry.volume_m3(theta_deg)
    dvolume_m3 = geometry.dvolume_m3_deg(theta_deg)
    area_m2 = geometry.wall_area_m2(theta_deg)
    pressure_pa = mass_kg * GAS_CONSTANT_J_KG_K * temperature_k / volume_m3
    motored_pa = mass_kg * GAS_CONSTANT_J_KG_K * motored_temperature_k / volume_m3
    velocity = woschni_velocity_m_s(C1_COMPRESSION_EXPANSION, mean_piston_speed_m_s, pressure_pa,
                                    motored_pa,
                                    geometry.displacement_m3, *reference,
                                    c2_m_s_k=C2_COMBUSTION_M_S_K)
    h_fired = woschni_htc_w_m2_k(geometry.bore_m, pressure_pa, temperature_k, velocity)
    h_motored = woschni_htc_w_m2_k(geometry.bore_m, motored_pa, motored_temperature_k,
                                   C1_COMPRESSION_EXPANSION * mean_piston_speed_m_s)
    release = heat_j * wiebe_rate_per_deg(theta_deg, start_deg, duration_deg, state.wiebe_a,
                                          state.wiebe_m)
    wall = h_fired * area_m2 * (temperature_k - state.wall_temperature_k) / omega_deg_s
    wall_motored = (h_motored * area_m2 * (motored_temperature_k - state.wall_temperature_k)
                    / omega_deg_s)
    cv = GAS_CONSTANT_J_KG_K / (gamma_of_temperature(temperature_k) - 1.0)
    cv_motored = GAS_CONSTANT_J_KG_K / (gamma_of_temperature(motored_temperature_k) - 1.0)
    d_temperature = (release - wall - pressure_pa * dvolume_m3) / (mass_kg * cv)
    d_motored = (-wall_motored - motored_pa * dvolume_m3) / (mass_kg * cv_motored)
    return d_temperature, d_motored


def simulate_cycles(speed_rpm, state: LoadState, geometry: EngineGeometry = EngineGeometry(),
                    n_cycles: int = 200,
                    rng: np.random.Generator | None = None, step_deg: float = 0.5,
                    residual_iterations: int = 4,
                    cyclic_variation: bool = True) -> CycleEnsemble:
    """Run ``n_cycles`` cycles at each speed of ``speed_rpm`` (vectorised over both)."""
    speeds = np.atleast_1d(np.asarray(speed_rpm, dtype=float))
    rng = np.random.default_rng(0) if rng is None else rng
    # residual gas: fixed point of the nominal cycle's exhaust temperature, per speed
    exhaust_k = np.full(speeds.shape, 1000.0 if state.firing else 400.0)
    for _ in range(residual_iterations):
        nominal = _run(speeds, state, geometry, exhaust_k, np.zeros((speeds.size, 1)),
                       np.zeros((speeds.size, 1)),
                       np.zeros((speeds.size, 1)), step_deg)
        exhaust_k = nominal[1]
    shape = (speeds.size, n_cycles)
    if cyclic_variation:
        d_start = rng.normal(0.0, state.start_sigma_deg, shape)
        d_duration = rng.normal(0.0, state.duration_sigma_deg, shape)
        d_charge = rng.normal(0.0, state.charge_cov, shape)
    else:
        d_start = d_duration = d_charge = np.zeros(shape)
    ensemble, _ = _run(speeds, state, geometry, exhaust_k, d_start, d_duration, d_charge, step_deg)
    return ensemble


def _run(speeds, state, geometry, exhaust_k, d_start, d_duration, d_charge, step_deg):
    """One pass of the cycle: the ensemble and the mean exhaust-stroke temperature per speed."""
    speed = speeds[:, None]
    omega_deg_s = 6.0 * speed
    piston = geometry.mean_piston_speed_m_s(speed)
    residual_k = exhaust_k[:, None]
    v_ivc = geometry.volume_m3(state.ivc_deg)
    # trapped charge: intake pressure at IVC; residual in the clearance volume at exhaust pressure
    m_residual = (state.exhaust_pressure_pa * geometry.clearance_m3
                  / (GAS_CONSTANT_J_KG_K * residual_k))
    fresh_k = state.intake_temperature_k + state.charge_heating_k
    # mixed temperature T (ideal gas, equal c_p): p V_ivc = (m_f + m_r) R T,
    # m_f R fresh = p V_ivc - m_r R T
    # -> energy balance m T = m_f fresh + m_r residual, with m = p V_ivc / (R T): solve for T
    p_ivc = state.intake_pressure_pa * (1.0 + d_charge)
    total_rt = p_ivc * v_ivc / GAS_CONSTANT_J_KG_K        # = m T
    t_ivc = total_rt / ((total_rt - m_residual * residual_k) / fresh_k + m_residual)
    mass = total_rt / t_ivc
    fuel_fraction = (1.0 - m_residual / mass) / (1.0 + state.lambda_air * state.stoich_afr)
    heat_j = (mass * fuel_fraction * state.lower_heating_value_j_kg * state.combustion_efficiency
              if state.firing else np.zeros_like(mass))
    start = state.wiebe_start_deg + d_start
    duration = np.maximum(state.wiebe_duration_deg + d_duration, 10.0)
    reference = (t_ivc, p_ivc, v_ivc)

    closed = np.arange(state.ivc_deg, state.evo_deg + 0.5 * step_deg, step_deg)
    temp = np.broadcast_to(t_ivc, d_start.shape).astype(float)
    temp_m = temp.copy()
    temps = np.empty(temp.shape + closed.shape)
    temps_m = np.empty_like(temps)
    temps[..., 0], temps_m[..., 0] = temp, temp_m
    args = (mass, geometry, state, omega_deg_s, piston, heat_j, start, duration, reference)
    for k in range(closed.size - 1):          # classical RK4 in crank angle
        th = closed[k]
        k1, l1 = _closed_rhs(th, temp, temp_m, *args)
        k2, l2 = _closed_rhs(th + step_deg / 2, temp + step_deg / 2 * k1,
                             temp_m + step_deg / 2 * l1, *args)
        k3, l3 = _closed_rhs(th + step_deg / 2, temp + step_deg / 2 * k2,
                             temp_m + step_deg / 2 * l2, *args)
        k4, l4 = _closed_rhs(th + step_deg, temp + step_deg * k3, temp_m + step_deg * l3, *args)
        temp = temp + step_deg / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        temp_m = temp_m + step_deg / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        temps[..., k + 1], temps_m[..., k + 1] = temp, temp_m
    vol_closed = geometry.volume_m3(closed)
    p_closed = mass[..., None] * GAS_CONSTANT_J_KG_K * temps / vol_closed
    pm_closed = mass[..., None] * GAS_CONSTANT_J_KG_K * temps_m / vol_closed
    velocity = woschni_velocity_m_s(C1_COMPRESSION_EXPANSION, piston[..., None], p_closed,
                                    pm_closed,
                                    geometry.displacement_m3, *(r[..., None] for r in reference),
                                    c2_m_s_k=C2_COMBUSTION_M_S_K)
    h_closed = woschni_htc_w_m2_k(geometry.bore_m, p_closed, temps, velocity)

    # gas exchange: blowdown EVO..BDC, exhaust stroke BDC..360, intake stroke -360..IVC
    p_evo, t_evo = p_closed[..., -1:], temps[..., -1:]
    blow = np.arange(state.evo_deg + step_deg, 180.0 + 0.5 * step_deg, step_deg)
    blend = 0.5 * (1.0 - np.cos(np.pi * (blow - state.evo_deg) / (180.0 - state.evo_deg)))
    p_blow = p_evo + (state.exhaust_pressure_pa - p_evo) * blend
    gamma_evo = gamma_of_temperature(t_evo)
    t_blow = t_evo * (p_blow / p_evo) ** ((gamma_evo - 1.0) / gamma_evo)
    exhaust = np.arange(180.0 + step_deg, 360.0, step_deg)
    t_exhaust = np.broadcast_to(t_blow[..., -1:], t_blow.shape[:-1] + exhaust.shape)
    p_exhaust = np.full_like(t_exhaust, state.exhaust_pressure_pa)
    intake = np.arange(-360.0, state.ivc_deg - 0.5 * step_deg, step_deg)
    t_intake = np.broadcast_to(t_ivc[..., None], t_ivc.shape + intake.shape)
    p_intake = np.broadcast_to(p_ivc[..., None], p_ivc.shape + intake.shape)
    w_exchange = C1_GAS_EXCHANGE * piston[..., None]
    p_open = np.concatenate([p_blow, p_exhaust], axis=-1)
    t_open = np.concatenate([t_blow, t_exhaust], axis=-1)
    h_open = woschni_htc_w_m2_k(geometry.bore_m, p_open, t_open, w_exchange)
    h_intake = woschni_htc_w_m2_k(geometry.bore_m, p_intake, t_intake, w_exchange)

    ensemble = CycleEnsemble(
        speed_rpm=speeds,
        theta_deg=np.concatenate([intake, closed, blow, exhaust]),
        pressure_pa=np.concatenate([p_intake, p_closed, p_open], axis=-1),
        motored_pressure_pa=np.concatenate([p_intake, pm_closed, p_open], axis=-1),
        temperature_k=np.concatenate([t_intake, temps, t_open], axis=-1),
        htc_w_m2_k=np.concatenate([h_intake, h_closed, h_open], axis=-1),
        heat_release_j=np.broadcast_to(heat_j, d_start.shape).copy(),
    )
    return ensemble, t_exhaust[..., 0].mean(axis=-1)


@dataclass
class DerivedMaps:
    """<alpha_c> and ACT over speed per load state, raw Woschni values (no area/location scale)."""

    speed_rpm: np.ndarray
    full_load_htc_w_m2_k: np.ndarray
    full_load_act_k: np.ndarray
    coasting_htc_w_m2_k: np.ndarray
    coasting_act_k: np.ndarray
    full_load_spread_w_m2_k: np.ndarray     # std over cycles of the cycle-mean HTC
    coasting_spread_w_m2_k: np.ndarray
    full_load: CycleEnsemble
    coasting: CycleEnsemble


def derive_maps(speed_rpm, n_cycles: int = 200, seed: int = 1967,
                geometry: EngineGeometry = EngineGeometry(),
                full_load: LoadState | None = None, coasting: LoadState | None = None,
                step_deg: float = 0.5) -> DerivedMaps:
    """Derive both load states' maps over ``speed_rpm`` with a seeded Generator."""
    rng = np.random.default_rng(seed)
    full = simulate_cycles(speed_rpm, full_load or full_load_state(), geometry, n_cycles, rng,
                           step_deg)
    coast = simulate_cycles(speed_rpm, coasting or coasting_state(), geometry, n_cycles, rng,
                            step_deg)
    return DerivedMaps(
        speed_rpm=np.asarray(speed_rpm, dtype=float),
        full_load_htc_w_m2_k=full.mean_htc_w_m2_k, full_load_act_k=full.act_k,
        coasting_htc_w_m2_k=coast.mean_htc_w_m2_k, coasting_act_k=coast.act_k,
        full_load_spread_w_m2_k=full.cycle_mean_htc_w_m2_k.std(axis=-1),
        coasting_spread_w_m2_k=coast.cycle_mean_htc_w_m2_k.std(axis=-1),
        full_load=full, coasting=coast,
    )


def scale_factor(derived, config) -> float:
    """Single factor s with config ~ s * derived, least squares in log (geometric mean ratio)."""
    return float(np.exp(np.mean(np.log(np.asarray(config) / np.asarray(derived)))))


def shape_deviation(derived, config) -> np.ndarray:
    """Relative difference of the scaled derived map to the config map, per speed."""
    derived, config = np.asarray(derived), np.asarray(config)
    return scale_factor(derived, config) * derived / config - 1.0


def speed_exponent(speed_rpm, htc) -> float:
    """Least-squares exponent b of htc ~ n^b."""
    return float(np.polyfit(np.log(speed_rpm), np.log(htc), 1)[0])


__all__ = ['EngineGeometry', 'LoadState', 'CycleEnsemble', 'DerivedMaps', 'full_load_state',
           'coasting_state',
           'woschni_htc_w_m2_k', 'woschni_velocity_m_s', 'wiebe_fraction', 'wiebe_rate_per_deg',
           'gamma_of_temperature', 'simulate_cycles', 'derive_maps', 'scale_factor',
           'shape_deviation',
           'speed_exponent']
