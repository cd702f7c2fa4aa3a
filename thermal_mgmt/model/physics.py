"""The paper's lumped engine model, pump, and control laws as scalar functions of floats.

Every function here is plain Python on floats with `math` only, so the nodes call them directly
and `kernel.py` compiles the very same functions with numba for the offline loops: one source
of truth for the physics and the laws.
"""
import math

FULL_LOAD = 1
COASTING = 0


def water_htc(flow_kg_s, reference_htc_w_m2_k, reference_flow_kg_s, reynolds_exponent):
    """alpha_w = alpha_ref * (m_dot / m_ref)^m  (paper eq. SeparationApproach), W/(m^2 K)."""
    return reference_htc_w_m2_k * (flow_kg_s / reference_flow_kg_s) ** reynolds_exponent


def effective_water_htc(flow_kg_s, reference_htc_w_m2_k, reference_flow_kg_s, reynolds_exponent,
                        water_wetted_area_m2, water_heat_capacity_j_kg_k):
    """HTC from the solid to the *inlet* water, with the water heating solved exactly.

    With q = alpha_w (T - T_w) per area, Q = A q and T_w = T_wi + Q / (m_dot c_pw), the implicit
    water equation is linear in T_w: T_w = (T_wi + r T) / (1 + r), r = A alpha_w / (m_dot c_pw).
    Hence q = alpha_w / (1 + r) * (T - T_wi): no iteration, no lag. Returns (alpha_eff, r).
    """
    alpha_w = water_htc(flow_kg_s, reference_htc_w_m2_k, reference_flow_kg_s, reynolds_exponent)
    capacity_flow = flow_kg_s * water_heat_capacity_j_kg_k
    ratio = water_wetted_area_m2 * alpha_w / capacity_flow
    return alpha_w * capacity_flow / (capacity_flow + water_wetted_area_m2 * alpha_w), ratio


def plant_step(temperature_k, flow_kg_s, combustion_htc_w_m2_k, act_k, dt_s,
               capacity_j_m2_k, area_ratio_chi, reference_htc_w_m2_k, reference_flow_kg_s,
               reynolds_exponent, water_wetted_area_m2, water_heat_capacity_j_kg_k,
               inlet_water_temperature_k):
    """Advance the head temperature by dt with flow and combustion side held over the step.

    C dT/dt = chi <alpha_c> (T_mod - T) + alpha_eff (T_wi - T) is linear in T for held inputs,
    so the exact exponential step is used: unconditionally stable, and it converges in dt only
    through how the held inputs sample the lap. Returns (next temperature K, water temperature K,
    heat flow solid -> water W), the last two at the start of the step.
    """
    alpha_eff, ratio = effective_water_htc(
        flow_kg_s, reference_htc_w_m2_k, reference_flow_kg_s, reynolds_exponent,
        water_wetted_area_m2, water_heat_capacity_j_kg_k)
    gas_side = area_ratio_chi * combustion_htc_w_m2_k
    conductance = gas_side + alpha_eff
    steady_k = (gas_side * act_k + alpha_eff * inlet_water_temperature_k) / conductance
    decay = math.exp(-conductance * (dt_s / capacity_j_m2_k))
    excess_k = temperature_k - inlet_water_temperature_k
    water_k = inlet_water_temperature_k + ratio * excess_k / (1.0 + ratio)
    heat_w = water_wetted_area_m2 * alpha_eff * excess_k
    return steady_k + (temperature_k - steady_k) * decay, water_k, heat_w


def pump_decay(dt_s, time_constant_s):
    """The pump's per-step decay factor exp(-dt / tau_p) (constant for a fixed step)."""
    return math.exp(-dt_s / time_constant_s)


def pump_advance(flow_kg_s, command_kg_s, decay, min_flow_kg_s, max_flow_kg_s):
    """One pump step with a precomputed `pump_decay`: the command is clipped to the limits."""
    command = min(max(command_kg_s, min_flow_kg_s), max_flow_kg_s)
    return command + (flow_kg_s - command) * decay


def pump_step(flow_kg_s, command_kg_s, dt_s, time_constant_s, min_flow_kg_s, max_flow_kg_s):
    """First-order pump G_p = 1/(tau_p s + 1), exact for a command held over dt, clipped."""
    return pump_advance(flow_kg_s, command_kg_s, pump_decay(dt_s, time_constant_s),
                        min_flow_kg_s, max_flow_kg_s)


def hydraulic_power_w(flow_kg_s, reference_pressure_drop_pa, reference_flow_kg_s,
                      water_density_kg_m3):
    """Hydraulic power of the circuit: dp = dp_ref (m_dot/m_ref)^2, P = dp * m_dot / rho (W)."""
    pressure_drop_pa = reference_pressure_drop_pa * (flow_kg_s / reference_flow_kg_s) ** 2
    return pressure_drop_pa * flow_kg_s / water_density_kg_m3


def feedforward_flow(combustion_htc_w_m2_k, act_k, target_k, area_ratio_chi, reference_htc_w_m2_k,
                     reference_flow_kg_s, reynolds_exponent, inlet_water_temperature_k,
                     min_flow_kg_s, max_flow_kg_s):
    """Nominal flow of the paper's feed-forward law (eq. AuxWaterMAss), clipped to the limits.

    Steady state with T = target and the water heating neglected (T_w = T_wi). Where the base of
    the power is not positive (coasting with T_mod below target, or target at or below T_wi) no
    flow could hold the target, and the least flow is the right answer: the minimum.
    """
    water_side = reference_htc_w_m2_k * (target_k - inlet_water_temperature_k)
    gas_side = area_ratio_chi * combustion_htc_w_m2_k * (act_k - target_k)
    if water_side <= 0.0 or gas_side <= 0.0:
        return min_flow_kg_s
    flow = reference_flow_kg_s * (gas_side / water_side) ** (1.0 / reynolds_exponent)
    return min(max(flow, min_flow_kg_s), max_flow_kg_s)


# IAPWS-IF97 saturation-temperature equation (eq. 31), coefficients n1..n10.
_IF97_N = (0.11670521452767e4, -0.72421316703206e6, -0.17073846940092e2, 0.12020824702470e5,
           -0.32325550322333e7, 0.14915108613530e2, -0.48232657361591e4, 0.40511340542057e6,
           -0.23855557567849, 0.65017534844798e3)


def saturation_temperature_k(pressure_pa):
    """Saturation temperature of water at a pressure (IAPWS-IF97 eq. 31, 611 Pa..22.064 MPa), K."""
    n1, n2, n3, n4, n5, n6, n7, n8, n9, n10 = _IF97_N
    beta = (pressure_pa / 1e6) ** 0.25
    e = beta * beta + n3 * beta + n6
    f = n1 * beta * beta + n4 * beta + n7
    g = n2 * beta * beta + n5 * beta + n8
    d = 2.0 * g / (-f - math.sqrt(f * f - 4.0 * e * g))
    return (n10 + d - math.sqrt((n10 + d) ** 2 - 4.0 * (n9 + n10 * d))) / 2.0


def mechanical_flow(speed_rpm, ratio_kg_s_rpm):
    """The mechanical reference pump: flow proportional to engine speed."""
    return ratio_kg_s_rpm * speed_rpm


def target_for_load(full_load, target_k, target_coasting_k):
    """Anticyclical target: one target per load state (equal targets = a fixed target)."""
    return target_k if full_load else target_coasting_k
