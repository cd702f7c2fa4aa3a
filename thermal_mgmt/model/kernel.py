"""Compiled closed-loop lap loops: the functions of `physics` and `pid`, jitted by numba.

One step (`_step`) is shared by the time-series runner (`run_series`) and the Monte Carlo runner
(`run_sets`, parallel over parameter sets, metrics accumulated, no time series kept). The state
travels in scalars (locals), not an array, so the compiled loop keeps it in registers.

The order of a step is the ring of the node graph: the plant publishes T_k; the controller answers
u_k; the pump applies u_k over the step and reports the flow it reaches, m_{k+1}; the plant
integrates T_k -> T_{k+1} with that flow held. Holding the pump's answer (rather than the flow at
the step start) keeps the sampled loop's dt error small: a PID lap std moves by ~0.005 K from
dt = 10 ms to 5 ms. The samples of step k are T_k, the flow of the step m_{k+1}, and the water
temperature and heat flow at T_k with that flow.
"""
import hashlib
import os
import sys
import types

import numba
import numpy as np
from numba import njit, prange

from thermal_mgmt.control import strategies
from thermal_mgmt.model import physics, pid, vector_math

# OpenMP worker threads spin after a parallel region and slow down the serial work that follows
# (a single lap ran 10x slower); numba's own workqueue layer sleeps instead.
if 'NUMBA_THREADING_LAYER' not in os.environ:
    numba.config.THREADING_LAYER = 'workqueue'

# numba's registries, loaded at the first compile or cache load, import numba.np.arraymath, and
# its import imports scipy.linalg (0.2-0.5 s of a Monte Carlo's start) only to see whether
# np.correlate and np.convolve may call BLAS; nothing compiled here calls them. So it is
# imported now with that probe failing: their inner product becomes numba's own loop.
if 'numba.np.arraymath' not in sys.modules and 'scipy.linalg' not in sys.modules:
    sys.modules['scipy.linalg.cython_blas'] = None   # importing it raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules['scipy.linalg.cython_blas']


def _keyed_cache_dir():
    """Point numba's cache at a directory keyed by the sources of the modules the kernel inlines.

    numba's on-disk cache checks only the stamp of the file that defines a function, but the
    kernel inlines `physics`, `pid` and `vector_math` (and the strategy codes of the registry),
    so an edit of a law would otherwise run a stale compiled kernel. Returns the previous
    setting.
    """
    digest = hashlib.sha256()
    for path in (physics.__file__, pid.__file__, vector_math.__file__, strategies.__file__,
                 __file__):
        with open(path, 'rb') as stream:
            digest.update(stream.read())
    previous = numba.config.CACHE_DIR
    base = previous or os.path.join(os.path.dirname(os.path.abspath(__file__)), '__pycache__')
    numba.config.CACHE_DIR = os.path.join(base, 'numba-' + digest.hexdigest()[:16])
    return previous


_previous_cache_dir = _keyed_cache_dir()   # restored at the end of this module

# the strategy codes the compiled loops branch on (the registry's kernel ids)
STRATEGIES = strategies.KERNEL_IDS
MECHANICAL, FEEDFORWARD = STRATEGIES[strategies.MECHANICAL], STRATEGIES['feedforward']
PID, FF_PID = STRATEGIES['pid'], STRATEGIES['ff_pid']


# numpy's error model: a float division by zero gives inf/nan instead of a test and a raise at
# every division (the parameters are validated once, so none occurs); those tests and their
# branches kept the compiler from overlapping the sets' chains in the Monte Carlo loops.
JIT_OPTIONS = {'cache': True, 'error_model': 'numpy'}


def _compile(module, overrides=None, **options):
    """Jitted clones of a module's functions, their globals resolving to each other's clones.

    `overrides` replace globals of the clones (after cloning); `options` are numba's (default
    JIT_OPTIONS).
    """
    env = dict(vars(module))
    for name, obj in vars(module).items():
        if isinstance(obj, types.FunctionType) and obj.__module__ == module.__name__:
            env[name] = njit(**(options or JIT_OPTIONS))(
                types.FunctionType(obj.__code__, env, name, obj.__defaults__))
    env.update(overrides or {})
    return env


# inlined by numba (as its IR) where it is called: LLVM would not inline the plant step with
# exp and log in it, and a call inside the set loop keeps the loop from vectorising.
INLINE_OPTIONS = dict(JIT_OPTIONS, inline='always')


@njit(**INLINE_OPTIONS)
def _water_htc_vector(flow_kg_s, reference_htc_w_m2_k, reference_flow_kg_s, reynolds_exponent):
    """`physics.water_htc` with its power from `vector_math` (test_model.py: equal to 4 ulp)."""
    return reference_htc_w_m2_k * vector_math.power(flow_kg_s / reference_flow_kg_s,
                                                    reynolds_exponent)


_physics, _pid = _compile(physics), _compile(pid)
# The Monte Carlo's plant: the same laws with exp and the power from `vector_math`, which
# vectorise across the sets (libm's scalar pow and exp took most of its time).
_plant_step_sets = _compile(physics, {'math': vector_math, 'water_htc': _water_htc_vector},
                            **INLINE_OPTIONS)['plant_step']
_plant_step = _physics['plant_step']
_pump_advance = _physics['pump_advance']
_pump_decay = _physics['pump_decay']
_hydraulic_power_w = _physics['hydraulic_power_w']
_feedforward_flow = _physics['feedforward_flow']
_mechanical_flow = _physics['mechanical_flow']
_pid_step = _pid['pid_step']
_start_bias = _pid['start_bias']

# Columns of run_sets' output.
(M_MEAN_T, M_STD_T, M_MIN_T, M_MAX_T, M_MEAN_FLOW, M_MEAN_HEAT, M_MEAN_HYD, M_MAX_HYD, M_STD_HYD,
 M_LAP_CHANGE) = range(10)
N_METRICS = 10


@njit(**JIT_OPTIONS)
def _step(strategy, speed, alpha_c, act, target, feedforward, temperature, flow, integral,
          previous, filtered, dt, ratio, gains, eng, pmp, decay):
    """One closed-loop step from (T_k, m_k) and the PID state.

    Returns (T_{k+1}, m_{k+1}, integral, filtered derivative, command, water T, heat flow).
    """
    if strategy == MECHANICAL:
        command = _mechanical_flow(speed, ratio)
    elif strategy == FEEDFORWARD:
        command = feedforward
    else:
        ff = feedforward if strategy == FF_PID else 0.0
        command, integral, filtered, _, _, _ = _pid_step(
            integral, previous, filtered, True, target, temperature, ff, dt,
            gains[0], gains[1], gains[2], gains[3], int(gains[4]), gains[5], pmp[1], pmp[2])
    flow = _pump_advance(flow, command, decay, pmp[1], pmp[2])
    temperature, water, heat = _plant_step(
        temperature, flow, alpha_c, act, dt,
        eng[0], eng[1], eng[2], eng[3], eng[4], eng[5], eng[6], eng[7])
    return temperature, flow, integral, filtered, command, water, heat


@njit(**JIT_OPTIONS)
def _feedforward_series(alpha_c, act, target, eng, pmp):
    out = np.empty(alpha_c.size)
    for k in range(alpha_c.size):
        out[k] = _feedforward_flow(alpha_c[k], act[k], target[k], eng[1], eng[2], eng[3], eng[4],
                                   eng[7], pmp[1], pmp[2])
    return out


def feedforward_series(alpha_c, act, target, eng, pmp):
    """The feed-forward nominal flow at every step (same law as the nodes)."""
    return _feedforward_series(alpha_c, act, target, eng, pmp)


@njit(**JIT_OPTIONS)
def _initial_integral(strategy, flow):
    """The PID's integral at the start of a run (`pid.start_bias`; 0 for the other laws)."""
    if strategy == PID or strategy == FF_PID:
        return _start_bias(strategy == FF_PID, flow)
    return 0.0


@njit(**JIT_OPTIONS)
def run_series(strategy, state0, speed, alpha_c, act, target, feedforward, dt, ratio, gains, eng,
               pmp, record_from):
    """Run all steps from state0 = (T_0, m_0).

    Records T, water T, heat, flow and command from step `record_from` on.
    """
    out = np.empty((5, speed.size - record_from))
    decay = _pump_decay(dt, pmp[0])
    temperature, flow = state0[0], state0[1]
    integral = _initial_integral(strategy, flow)
    filtered, previous = 0.0, temperature
    for k in range(speed.size):
        current = temperature
        temperature, flow, integral, filtered, command, water, heat = _step(
            strategy, speed[k], alpha_c[k], act[k], target[k], feedforward[k], current, flow,
            integral, previous, filtered, dt, ratio, gains, eng, pmp, decay)
        previous = current
        if k >= record_from:
            j = k - record_from
            out[0, j], out[1, j], out[2, j] = current, water, heat
            out[3, j], out[4, j] = flow, command
    return out


# Sets per parallel task. Within a task the step loop is outer and the sets inner: every set
# of a step uses the same lap inputs and no set waits on another, so the CPU overlaps the sets'
# dependent chains (T -> PID -> pump -> pow/exp -> T). A step is three loops over the sets with
# no branch on the strategy inside: the PID laws, the pump and plant (pow and exp from
# `vector_math`), and the accumulation of the metrics; each vectorises (4 sets per instruction).
# A strategy test inside the set loop keeps the compiler from overlapping the sets.
CHUNK = 256


@njit(**JIT_OPTIONS)
def _advance_sets(strategy, mode, k, speed, alpha_c, act, target, feedforward, dt, ratio, eng,
                  pmp, decay, kp, ki, kd, filter_s, tracking_s, temperature, flow, previous,
                  filtered, integral, command, heat):
    """Step k for every set of a chunk: afterwards `previous` holds T_k, `heat` its heat flow."""
    # The step's inputs as locals: read from arrays inside the set loops they would be loads the
    # compiler must check against the stores, and past a few such checks it does not vectorise.
    low, high, target_k, alpha_k, act_k = pmp[1], pmp[2], target[k], alpha_c[k], act[k]
    e0, e1, e2, e3, e4, e5, e6, e7 = eng[0], eng[1], eng[2], eng[3], eng[4], eng[5], eng[6], eng[7]
    if strategy == PID or strategy == FF_PID:
        ff = feedforward[k] if strategy == FF_PID else 0.0
        for b in range(temperature.size):
            command[b], integral[b], filtered[b], _, _, _ = _pid_step(
                integral[b], previous[b], filtered[b], True, target_k, temperature[b], ff, dt,
                kp[b], ki[b], kd[b], filter_s[b], mode, tracking_s[b], low, high)
    elif strategy == MECHANICAL:
        command[:] = _mechanical_flow(speed[k], ratio)
    else:
        command[:] = feedforward[k]
    for b in range(temperature.size):
        now = temperature[b]
        moved = _pump_advance(flow[b], command[b], decay, low, high)
        temperature[b], _, heat[b] = _plant_step_sets(now, moved, alpha_k, act_k, dt,
                                                      e0, e1, e2, e3, e4, e5, e6, e7)
        flow[b] = moved
        previous[b] = now


@njit(parallel=True, **JIT_OPTIONS)
def run_sets(strategy, state0, speed, alpha_c, act, target, feedforward, dt, ratio, gains_sets,
             eng, pmp, hyd, record_from, steps_per_lap):
    """Metrics (N_METRICS columns; heat in W) of every gain set (rows of gains_sets), in parallel.

    M_LAP_CHANGE is the largest change of the temperature metrics (mean, std, min, max) from the
    lap before the scored one (NaN with a single lap). Every row must share one anti-windup mode.
    """
    n_sets = gains_sets.shape[0]
    out = np.empty((n_sets, N_METRICS))
    n = speed.size - record_from
    previous_from = max(record_from - steps_per_lap, 0)
    decay = _pump_decay(dt, pmp[0])
    shift = state0[0]
    mode = int(gains_sets[0, 4]) if n_sets else 0
    for chunk in prange((n_sets + CHUNK - 1) // CHUNK):
        first = chunk * CHUNK
        size = min(CHUNK, n_sets - first)
        kp = np.ascontiguousarray(gains_sets[first:first + size, 0])
        ki = np.ascontiguousarray(gains_sets[first:first + size, 1])
        kd = np.ascontiguousarray(gains_sets[first:first + size, 2])
        filter_s = np.ascontiguousarray(gains_sets[first:first + size, 3])
        tracking_s = np.ascontiguousarray(gains_sets[first:first + size, 5])
        temperature = np.full(size, state0[0])
        flow = np.full(size, state0[1])
        previous = np.full(size, state0[0])
        filtered = np.zeros(size)
        integral = np.full(size, _initial_integral(strategy, state0[1]))
        command = np.empty(size)
        heat = np.empty(size)
        sum_t, sum_t2 = np.zeros(size), np.zeros(size)
        min_t, max_t = np.full(size, np.inf), np.full(size, -np.inf)
        sum_flow, sum_heat = np.zeros(size), np.zeros(size)
        sum_hyd, sum_hyd2, max_hyd = np.zeros(size), np.zeros(size), np.zeros(size)
        prev_t, prev_t2 = np.zeros(size), np.zeros(size)
        prev_min, prev_max = np.full(size, np.inf), np.full(size, -np.inf)
        for k in range(speed.size):
            _advance_sets(strategy, mode, k, speed, alpha_c, act, target, feedforward, dt,
                          ratio, eng, pmp, decay, kp, ki, kd, filter_s, tracking_s,
                          temperature, flow, previous, filtered, integral, command, heat)
            if k >= record_from:
                for b in range(size):
                    dev = previous[b] - shift
                    power = _hydraulic_power_w(flow[b], hyd[0], hyd[1], hyd[2])
                    sum_t[b] += dev
                    sum_t2[b] += dev * dev
                    min_t[b] = min(min_t[b], previous[b])
                    max_t[b] = max(max_t[b], previous[b])
                    sum_flow[b] += flow[b]
                    sum_heat[b] += heat[b]
                    sum_hyd[b] += power
                    sum_hyd2[b] += power * power
                    max_hyd[b] = max(max_hyd[b], power)
            elif k >= previous_from:
                for b in range(size):
                    dev = previous[b] - shift
                    prev_t[b] += dev
                    prev_t2[b] += dev * dev
                    prev_min[b] = min(prev_min[b], previous[b])
                    prev_max[b] = max(prev_max[b], previous[b])
        for b in range(size):
            row = out[first + b]
            mean_dev = sum_t[b] / n
            row[M_MEAN_T] = shift + mean_dev
            row[M_STD_T] = np.sqrt(max(sum_t2[b] / n - mean_dev * mean_dev, 0.0))
            row[M_MIN_T] = min_t[b]
            row[M_MAX_T] = max_t[b]
            row[M_MEAN_FLOW] = sum_flow[b] / n
            row[M_MEAN_HEAT] = sum_heat[b] / n
            mean_hyd = sum_hyd[b] / n
            row[M_MEAN_HYD] = mean_hyd
            row[M_MAX_HYD] = max_hyd[b]
            row[M_STD_HYD] = np.sqrt(max(sum_hyd2[b] / n - mean_hyd * mean_hyd, 0.0))
            if record_from >= steps_per_lap:
                prev_dev = prev_t[b] / steps_per_lap
                prev_std = np.sqrt(max(prev_t2[b] / steps_per_lap - prev_dev * prev_dev, 0.0))
                row[M_LAP_CHANGE] = max(abs(mean_dev - prev_dev), abs(row[M_STD_T] - prev_std),
                                        abs(min_t[b] - prev_min[b]), abs(max_t[b] - prev_max[b]))
            else:
                row[M_LAP_CHANGE] = np.nan
    return out


numba.config.CACHE_DIR = _previous_cache_dir
