"""The water side of the detailed plant: coolant properties, friction, Nu(Re, Pr), the flow split.

Each correlation is a small compiled function with its source and validity range; the tests
(test/test_detailed_water.py) check them against `ht`, `fluids` and `iapws` to 1e-9 (the
correlations) or 5e-5 (the property table's interpolation).

Passages: every cylinder's head-jacket segment, block-jacket segment and exhaust-bridge passage
is one passage with a cross-section A, a hydraulic diameter D and a heated length L. The three
branches (head jacket, bridge passages, block jacket) run in parallel between the inlet and the
outlet manifold; the total flow divides so that their pressure drops are equal,
dp_b = (f(Re_b) L_b / D_b + K_b) rho v_b^2 / 2, so the split moves with the flow (a small
passage turns laminar first and loses its share at low flow).
"""

import math

import numpy as np
from numba import njit

LAMINAR_RE = 2300.0  # below: laminar (ht.conv_internal.LAMINAR_TRANSITION_PIPE)
TURBULENT_RE = 4000.0  # above: Gnielinski alone (valid 2300 <= Re <= 5e6, 0.5 < Pr <= 2000)
PROPERTY_STEP_K = 0.5  # the property table's spacing
PROPERTY_RANGE_K = (280.0, 640.0)  # the table's span (liquid below the critical point)
BRANCHES = ('head', 'bridge', 'block')
HEAD, BRIDGE, BLOCK = range(3)


@njit(cache=True)
def friction_laminar(re):
    """Darcy friction factor of laminar pipe flow, 64 / Re (Hagen-Poiseuille; Re < 2300)."""
    return 64.0 / re


@njit(cache=True)
def friction_filonenko(re):
    """Darcy friction factor of a smooth tube, (1.82 log10 Re - 1.64)^-2.

    Filonenko (1954), the friction Gnielinski's correlation is stated with (VDI Heat Atlas G1,
    eq. 27); 1e4 <= Re <= 1e7 within 2 % of Prandtl-von Karman-Nikuradse (the smooth-pipe law),
    used here from Re = 4000 (within 4 % there).
    """
    return (1.82 * math.log10(re) - 1.64) ** -2


@njit(cache=True)
def friction(re):
    """Darcy friction factor: laminar below 2300, Filonenko above 4000, linear in Re between."""
    if re <= LAMINAR_RE:
        return friction_laminar(max(re, 1.0))
    if re >= TURBULENT_RE:
        return friction_filonenko(re)
    w = (re - LAMINAR_RE) / (TURBULENT_RE - LAMINAR_RE)
    return (1.0 - w) * friction_laminar(LAMINAR_RE) + w * friction_filonenko(TURBULENT_RE)


@njit(cache=True)
def nusselt_gnielinski(re, pr, fd):
    """Gnielinski (1976): (fd/8)(Re - 1000) Pr / (1 + 12.7 (fd/8)^0.5 (Pr^(2/3) - 1)).

    As ht.conv_internal.turbulent_Gnielinski; 2300 <= Re <= 5e6, 0.5 < Pr <= 2000.
    """
    root = (fd / 8.0) ** 0.5
    return (fd / 8.0) * (re - 1e3) * pr / (1.0 + 12.7 * root * (pr ** (2.0 / 3.0) - 1.0))


@njit(cache=True)
def nusselt_hausen(re, pr, d_over_l):
    """Hausen (1943): thermally developing laminar flow, 3.66 + 0.0668 Gz / (1 + 0.04 Gz^(2/3)).

    Gz = Re Pr D / L; as ht.conv_internal.laminar_entry_thermal_Hausen; Re < 2300.
    """
    gz = d_over_l * re * pr
    return 3.66 + (0.0668 * gz) / (1.0 + 0.04 * gz ** (2.0 / 3.0))


@njit(cache=True)
def nusselt(re, pr, d_over_l):
    """Nu of a passage: Hausen below Re 2300, Gnielinski above 4000, blended linearly in Re.

    The blend is the VDI Heat Atlas (G1, eq. 30) form, Nu = (1 - g) Nu_lam(2300) + g Nu_turb
    with g = (Re - 2300) / (Re_t - 2300), with its upper end Re_t at 4000 instead of 1e4 (above
    4000 Gnielinski alone is inside its own validity range).
    """
    if re <= LAMINAR_RE:
        return nusselt_hausen(re, pr, d_over_l)
    if re >= TURBULENT_RE:
        return nusselt_gnielinski(re, pr, friction_filonenko(re))
    w = (re - LAMINAR_RE) / (TURBULENT_RE - LAMINAR_RE)
    lam = nusselt_hausen(LAMINAR_RE, pr, d_over_l)
    turb = nusselt_gnielinski(TURBULENT_RE, pr, friction_filonenko(TURBULENT_RE))
    return (1.0 - w) * lam + w * turb


def property_table(pressure_pa):
    """(temperatures K, rho kg/m^3, mu Pa s, k W/(m K), cp J/(kg K)) of liquid water, IAPWS-IF97.

    At `pressure_pa`; above the saturation temperature there the liquid is taken at 1.05 x its
    saturation pressure (a subcooled film on a superheated wall: the properties of the liquid
    that touches the wall; pressure moves them by far less than temperature does).
    """
    from iapws import IAPWS97

    lo, hi = PROPERTY_RANGE_K
    temps = np.arange(lo, hi + 0.5 * PROPERTY_STEP_K, PROPERTY_STEP_K)
    rows = []
    for t in temps:
        p_mpa = pressure_pa / 1e6
        sat = IAPWS97(T=float(t), x=0.0).P
        state = IAPWS97(T=float(t), P=max(p_mpa, 1.05 * sat))
        rows.append((state.rho, state.mu, state.k, state.cp * 1e3))
    rho, mu, k, cp = np.array(rows).T
    return temps, rho, mu, k, cp


def saturation_temperature_k(pressure_pa):
    """Saturation temperature of water at `pressure_pa` (IAPWS-IF97)."""
    from iapws import IAPWS97

    return float(IAPWS97(P=pressure_pa / 1e6, x=0.0).T)


@njit(cache=True)
def lookup(table_t0, step, values, t):
    """Linear interpolation in an evenly spaced table (clamped at its ends)."""
    x = (t - table_t0) / step
    i = int(math.floor(x))
    if i < 0:
        return values[0]
    if i >= values.size - 1:
        return values[values.size - 1]
    w = x - i
    return (1.0 - w) * values[i] + w * values[i + 1]


@njit(cache=True)
def branch_pressure_drop(flow_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu):
    """Dp (Pa) of a branch of `parallel` equal passages carrying `flow_kg_s` in all."""
    m = flow_kg_s / parallel
    re = m * diameter_m / (area_m2 * mu)
    v = m / (rho * area_m2)
    return (friction(re) * length_m / diameter_m + loss) * 0.5 * rho * v * v


@njit(cache=True)
def _illinois(a, fa, b, fb, x, fx, side):
    """The bracket [a, b] (fa < 0 < fb) after the regula falsi point x: the Illinois rule.

    The end kept twice in a row has its value halved, so the bracket shrinks from both sides.
    Returns (a, fa, b, fb, side), side the end replaced (1: b, -1: a).
    """
    if fx > 0.0:
        if side == 1:
            fa *= 0.5
        return a, fa, x, fx, 1
    if side == -1:
        fb *= 0.5
    return x, fx, b, fb, -1


@njit(cache=True)
def _branch_flow(dp, area_m2, diameter_m, length_m, loss, parallel, rho, mu, total):
    """The flow (kg/s) of a branch at pressure drop dp, at most `total`.

    dp rises monotonically with the flow, so the Illinois method on [0, total] converges (to a
    relative 1e-14 of `total`, typically in under ten evaluations).
    """
    a, fa = 0.0, -dp
    b = total
    fb = branch_pressure_drop(b, area_m2, diameter_m, length_m, loss, parallel, rho, mu) - dp
    if fb <= 0.0:
        return total
    side = 0
    for _ in range(100):
        x = b - fb * (b - a) / (fb - fa)
        fx = branch_pressure_drop(x, area_m2, diameter_m, length_m, loss, parallel, rho, mu) - dp
        a, fa, b, fb, side = _illinois(a, fa, b, fb, x, fx, side)
        if abs(fx) <= 1e-14 * dp or b - a <= 1e-15 * total:
            break
    return x


@njit(cache=True)
def _excess(log_dp, total, area_m2, diameter_m, length_m, loss, parallel, rho, mu, flows):
    dp = math.exp(log_dp)
    s = 0.0
    for b in range(area_m2.size):
        flows[b] = _branch_flow(dp, area_m2[b], diameter_m[b], length_m[b], loss[b],
                                parallel[b], rho, mu, total)
        s += flows[b]
    return s - total


@njit(cache=True)
def split(total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu):
    """Flow per branch (kg/s) with equal pressure drops, summing to `total_kg_s`.

    Per-branch arrays (A, D, L, K, passages in parallel); rho, mu of the water. The Illinois
    method on the logarithm of the common pressure drop, each branch's flow by the same method:
    every function is monotone, so it converges for any positive inputs; the branch flows sum
    to the total within 1e-12 before the last rescaling.
    """
    n = area_m2.size
    flows = np.empty(n)
    # A bracket around the pressure drop of fully rough branches (friction at the split-free
    # Re of each branch): the true drop lies within a factor of a few of it.
    conductance = 0.0
    for b in range(n):
        m = total_kg_s / n / parallel[b]
        fd = friction(m * diameter_m[b] / (area_m2[b] * mu))
        conductance += parallel[b] * area_m2[b] * math.sqrt(
            2.0 * rho / (fd * length_m[b] / diameter_m[b] + loss[b]))
    guess = 2.0 * math.log(total_kg_s / conductance)
    a_, b_ = guess - 1.0, guess + 1.0
    fa = _excess(a_, total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu, flows)
    while fa > 0.0:
        a_ -= 2.0
        fa = _excess(a_, total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu,
                     flows)
    fb = _excess(b_, total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu, flows)
    while fb < 0.0:
        b_ += 2.0
        fb = _excess(b_, total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu,
                     flows)
    side = 0
    for _ in range(200):
        x = b_ - fb * (b_ - a_) / (fb - fa)
        fx = _excess(x, total_kg_s, area_m2, diameter_m, length_m, loss, parallel, rho, mu, flows)
        if abs(fx) <= 1e-13 * total_kg_s:
            break
        a_, fa, b_, fb, side = _illinois(a_, fa, b_, fb, x, fx, side)
    return flows * (total_kg_s / flows.sum())


@njit(cache=True)
def passage_htc(flow_kg_s, area_m2, diameter_m, length_m, film_k, table_t0, step, mu_t, k_t, cp_t):
    """(h W/(m^2 K), Re) of a passage carrying `flow_kg_s`, properties at its film temperature."""
    mu = lookup(table_t0, step, mu_t, film_k)
    k = lookup(table_t0, step, k_t, film_k)
    cp = lookup(table_t0, step, cp_t, film_k)
    re = flow_kg_s * diameter_m / (area_m2 * mu)
    pr = cp * mu / k
    return nusselt(re, pr, diameter_m / length_m) * k / diameter_m, re
