"""Linearisation at an operating point and Kessler's PID rule (paper eqs. LinearI/LinearII).

The paper's engine time constant tau_e = C / alpha_w0 drops the combustion-side conductance and
its gain neglects the water heating; `linearise` returns the paper's values (with the corrected
reference term alpha_ref / m_ref^m) and the exact linearisation of the full model at the same
point, so the difference is visible.
"""
import math
from dataclasses import dataclass

from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.physics import effective_water_htc, water_htc


@dataclass(frozen=True)
class Linearisation:
    """Engine PT1 around an operating point: tau_e (s) and k_se (K s/kg), paper vs exact."""

    flow_kg_s: float
    speed_rpm: float
    temperature_k: float
    water_temperature_k: float
    paper_tau_e_s: float
    paper_k_se_k_s_kg: float
    exact_tau_e_s: float
    exact_k_se_k_s_kg: float


def linearise(config, flow_kg_s, speed_rpm, full_load=True):
    """Linearise at the steady state of flow m_0 and the combustion side at (speed, load)."""
    e = config.engine
    alpha_c, act = CombustionModel(config.combustion).point(speed_rpm, full_load)
    gas_side = e.area_ratio_chi * alpha_c
    alpha_eff, ratio = effective_water_htc(flow_kg_s, e.reference_htc_w_m2_k,
                                           e.reference_flow_kg_s, e.reynolds_exponent,
                                           e.water_wetted_area_m2, e.water_heat_capacity_j_kg_k)
    inlet_k = e.inlet_water_temperature_k
    temperature_k = (gas_side * act + alpha_eff * inlet_k) / (gas_side + alpha_eff)
    water_k = inlet_k + ratio * (temperature_k - inlet_k) / (1 + ratio)
    m = e.reynolds_exponent
    alpha_w0 = water_htc(flow_kg_s, e.reference_htc_w_m2_k, e.reference_flow_kg_s, m)
    paper_tau = e.capacity_j_m2_k / alpha_w0
    paper_gain = ((water_k - temperature_k) / alpha_w0 * m * flow_kg_s ** (m - 1)
                  * e.reference_htc_w_m2_k / e.reference_flow_kg_s ** m)
    # d alpha_eff / d m_dot with r = A alpha_w / (m_dot c_pw): (alpha_w / m_dot)(m + r)/(1 + r)^2
    d_alpha = alpha_w0 / flow_kg_s * (m + ratio) / (1 + ratio) ** 2
    conductance = gas_side + alpha_eff
    exact_tau = e.capacity_j_m2_k / conductance
    exact_gain = d_alpha * (e.inlet_water_temperature_k - temperature_k) / conductance
    return Linearisation(flow_kg_s, speed_rpm, temperature_k, water_k, paper_tau, paper_gain,
                         exact_tau, exact_gain)


# The paper's representative operating point for tau_e and k_se (section "Control strategy").
PAPER_WATER_TEMPERATURE_K = 373.0
PAPER_TEMPERATURE_K = 419.0


def paper_point(config, flow_kg_s, water_temperature_k=PAPER_WATER_TEMPERATURE_K,
                temperature_k=PAPER_TEMPERATURE_K):
    """The paper's eqs. LinearI/LinearII at its stated point (T_w0, T_cyl0) and flow m_0.

    Returns (tau_e s, k_se K s/kg): tau_e = C / alpha_w0, k_se = (T_w0 - T_cyl0) / alpha_w0 *
    m alpha_ref m_0^(m-1) / m_ref^m.
    """
    e = config.engine
    m = e.reynolds_exponent
    alpha_w0 = water_htc(flow_kg_s, e.reference_htc_w_m2_k, e.reference_flow_kg_s, m)
    gain = ((water_temperature_k - temperature_k) / alpha_w0 * m * flow_kg_s ** (m - 1)
            * e.reference_htc_w_m2_k / e.reference_flow_kg_s ** m)
    return e.capacity_j_m2_k / alpha_w0, gain


def controller_time_constants(kp, ki, kd):
    """T_R1 >= T_R2 of G_c = kI (1 + T_R1 s)(1 + T_R2 s) / s (paper eq. Controler_Basic_Mod).

    kP = kI (T_R1 + T_R2), kD = kI T_R1 T_R2: the roots of x^2 - (kP/kI) x + kD/kI. None when
    kI = 0 or the roots are not real.
    """
    if ki == 0:
        return None
    total, product = kp / ki, kd / ki
    discriminant = total * total - 4.0 * product
    if discriminant < 0:
        return None
    root = math.sqrt(discriminant)
    return (total + root) / 2.0, (total - root) / 2.0


def kessler_gains(tau_e_s, k_se_k_s_kg, tau_p_s, tau_c_s):
    """PID gains compensating tau_p and tau_e; closed loop 1/(1 + tau_c s).

    k_I = 1/(tau_c k_se), k_P = k_I (tau_e + tau_p), k_D = k_I tau_e tau_p.
    Returns (kP kg/(K s), kI kg/(K s^2), kD kg/K).
    """
    ki = 1.0 / (tau_c_s * k_se_k_s_kg)
    return ki * (tau_e_s + tau_p_s), ki, ki * tau_e_s * tau_p_s
