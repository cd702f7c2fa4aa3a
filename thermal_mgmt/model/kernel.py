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
import os
import types

import numba
import numpy as np
from numba import njit, prange

from thermal_mgmt.model import physics, pid

# OpenMP worker threads spin after a parallel region and slow down the serial work that follows
# (a single lap ran 10x slower); numba's own workqueue layer sleeps instead.
if 'NUMBA_THREADING_LAYER' not in os.environ:
    numba.config.THREADING_LAYER = 'workqueue'

MECHANICAL, FEEDFORWARD, PID, FF_PID = 0, 1, 2, 3
STRATEGIES = {'mechanical': MECHANICAL, 'feedforward': FEEDFORWARD, 'pid': PID, 'ff_pid': FF_PID}


def _compile(module):
    """Jitted clones of a module's functions whose globals resolve to each other's jitted clones."""
    env = dict(vars(module))
    for name, obj in vars(module).items():
        if isinstance(obj, types.FunctionType) and obj.__module__ == module.__name__:
            env[name] = njit(cache=True)(types.FunctionType(obj.__code__, env, name, obj.__defaults__))
    return env


_physics, _pid = _compile(physics), _compile(pid)
_plant_step = _physics['plant_step']
_pump_advance = _physics['pump_advance']
_pump_decay = _physics['pump_decay']
_hydraulic_power_w = _physics['hydraulic_power_w']
_feedforward_flow = _physics['feedforward_flow']
_mechanical_flow = _physics['mechanical_flow']
_pid_step = _pid['pid_step']
_start_bias = _pid['start_bias']

# Indices of the accumulated metrics in run_sets' output.
(M_MEAN_T, M_STD_T, M_MIN_T, M_MAX_T, M_MEAN_FLOW, M_MEAN_HEAT, M_MEAN_HYD, M_MAX_HYD) = range(8)
N_METRICS = 8


@njit(cache=True)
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


@njit(cache=True)
def _feedforward_series(alpha_c, act, target, eng, pmp):
    out = np.empty(alpha_c.size)
    for k in range(alpha_c.size):
        out[k] = _feedforward_flow(alpha_c[k], act[k], target[k], eng[1], eng[2], eng[3], eng[4],
                                   eng[7], pmp[1], pmp[2])
    return out


def feedforward_series(alpha_c, act, target, eng, pmp):
    """The feed-forward nominal flow at every step (same law as the nodes)."""
    return _feedforward_series(alpha_c, act, target, eng, pmp)


@njit(cache=True)
def _initial_integral(strategy, flow):
    """The PID's integral at the start of a run (`pid.start_bias`; 0 for the other laws)."""
    if strategy == PID or strategy == FF_PID:
        return _start_bias(strategy == FF_PID, flow)
    return 0.0


@njit(cache=True)
def run_series(strategy, state0, speed, alpha_c, act, target, feedforward, dt, ratio, gains, eng,
               pmp, record_from):
    """Run all steps from state0 = (T_0, m_0); record T, water T, heat, flow, command from
    step `record_from` on."""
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
            out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = current, water, heat, flow, command
    return out


# Sets advanced together by one thread: a closed-loop step is one serial chain of dependent
# operations (T -> PID -> pump -> pow/exp -> T), so its cost is latency; interleaving independent
# sets lets the CPU overlap their chains (about 2x faster than one set at a time).
BLOCK = 8


@njit(cache=True, parallel=True)
def run_sets(strategy, state0, speed, alpha_c, act, target, feedforward, dt, ratio, gains_sets,
             eng, pmp, hyd, record_from):
    """Metrics (N_METRICS columns; heat in W) of every gain set (rows of gains_sets), in parallel."""
    n_sets = gains_sets.shape[0]
    out = np.empty((n_sets, N_METRICS))
    n = speed.size - record_from
    decay = _pump_decay(dt, pmp[0])
    shift = state0[0]
    for block in prange((n_sets + BLOCK - 1) // BLOCK):
        first = block * BLOCK
        size = min(BLOCK, n_sets - first)
        temperature = np.full(size, state0[0])
        flow = np.full(size, state0[1])
        previous = np.full(size, state0[0])
        filtered = np.zeros(size)
        integral = np.empty(size)
        for b in range(size):
            integral[b] = _initial_integral(strategy, state0[1])
        acc = np.zeros((size, N_METRICS))
        acc[:, M_MIN_T] = np.inf
        acc[:, M_MAX_T] = -np.inf
        for k in range(speed.size):
            for b in range(size):
                current = temperature[b]
                temperature[b], flow[b], integral[b], filtered[b], _, _, heat = _step(
                    strategy, speed[k], alpha_c[k], act[k], target[k], feedforward[k], current,
                    flow[b], integral[b], previous[b], filtered[b], dt, ratio,
                    gains_sets[first + b], eng, pmp, decay)
                previous[b] = current
                if k >= record_from:
                    dev = current - shift
                    acc[b, M_MEAN_T] += dev
                    acc[b, M_STD_T] += dev * dev
                    acc[b, M_MIN_T] = min(acc[b, M_MIN_T], current)
                    acc[b, M_MAX_T] = max(acc[b, M_MAX_T], current)
                    acc[b, M_MEAN_FLOW] += flow[b]
                    acc[b, M_MEAN_HEAT] += heat
                    power = _hydraulic_power_w(flow[b], hyd[0], hyd[1], hyd[2])
                    acc[b, M_MEAN_HYD] += power
                    acc[b, M_MAX_HYD] = max(acc[b, M_MAX_HYD], power)
        for b in range(size):
            mean_dev = acc[b, M_MEAN_T] / n
            row = out[first + b]
            row[M_MEAN_T] = shift + mean_dev
            row[M_STD_T] = np.sqrt(max(acc[b, M_STD_T] / n - mean_dev * mean_dev, 0.0))
            row[M_MIN_T] = acc[b, M_MIN_T]
            row[M_MAX_T] = acc[b, M_MAX_T]
            row[M_MEAN_FLOW] = acc[b, M_MEAN_FLOW] / n
            row[M_MEAN_HEAT] = acc[b, M_MEAN_HEAT] / n
            row[M_MEAN_HYD] = acc[b, M_MEAN_HYD] / n
            row[M_MAX_HYD] = acc[b, M_MAX_HYD]
    return out
