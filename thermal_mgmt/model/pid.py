"""The paper's parallel PID kP + kI/s + kD*s with limits, anti-windup and bumpless transfer.

`pid_step` and `pid_track` are pure functions of floats (numba compiles them for the offline
loops); `Pid` wraps them for the nodes with an API after simple-pid: one object, explicit dt,
output limits, and a bumpless start from a given output.

Conventions: error = target - temperature (K); negative gains (hotter -> more flow); the integral
state is kept in output units (kg/s) so gain changes do not bump it; the derivative acts on the
measurement (no kick on a target change) through a first-order filter.
"""
import math

from thermal_mgmt.model.params import ANTI_WINDUP_MODES, PidParams, _validate_pid

NO_ANTI_WINDUP, CONDITIONAL, BACK_CALCULATION = 0, 1, 2


def anti_windup_code(name):
    """The integer code of an anti-windup mode name (for the compiled loops)."""
    return ANTI_WINDUP_MODES.index(name)


def _derivative(temperature_k, previous_k, has_previous, filtered, dt_s, filter_s):
    raw = -(temperature_k - previous_k) / dt_s if has_previous else 0.0
    return filtered + (raw - filtered) * dt_s / (filter_s + dt_s)


def pid_step(integral_kg_s, previous_k, filtered_k_s, has_previous, target_k, temperature_k,
             feedforward_kg_s, dt_s, kp, ki, kd, filter_s, mode, tracking_time_s,
             min_flow_kg_s, max_flow_kg_s):
    """One PID update. Returns (output, integral, filtered derivative, P term, D term, saturated).

    The feed-forward flow is added inside the saturation, so anti-windup sees the total command.
    Modes: none (the paper's runs: the integral winds up freely), conditional integration
    (freeze the integral while it would push further into saturation), back-calculation
    (bleed the integral with (u_sat - u) / T_t).
    """
    error_k = target_k - temperature_k
    filtered = _derivative(temperature_k, previous_k, has_previous, filtered_k_s, dt_s, filter_s)
    p_term = kp * error_k
    d_term = kd * filtered
    increment = ki * error_k * dt_s
    unsaturated = feedforward_kg_s + p_term + integral_kg_s + increment + d_term
    output = min(max(unsaturated, min_flow_kg_s), max_flow_kg_s)
    saturated = output != unsaturated
    if mode == CONDITIONAL:
        if not ((unsaturated > max_flow_kg_s and increment > 0.0)
                or (unsaturated < min_flow_kg_s and increment < 0.0)):
            integral_kg_s += increment
    elif mode == BACK_CALCULATION:
        integral_kg_s += increment + (output - unsaturated) * dt_s / tracking_time_s
    else:
        integral_kg_s += increment
    return output, integral_kg_s, filtered, p_term, d_term, saturated


def pid_track(applied_kg_s, previous_k, filtered_k_s, has_previous, target_k, temperature_k,
              feedforward_kg_s, dt_s, kp, kd, filter_s):
    """Follow an applied flow while inactive: back-calculate the integral so output == applied.

    Returns (integral, filtered derivative); the switch to this controller is then bumpless.
    """
    filtered = _derivative(temperature_k, previous_k, has_previous, filtered_k_s, dt_s, filter_s)
    integral = applied_kg_s - feedforward_kg_s - kp * (target_k - temperature_k) - kd * filtered
    return integral, filtered


def _check(name, value):
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r} is not finite')


class Pid:
    """A PID controller for the flow command (kg/s) from a temperature (K), simple-pid style.

    `update` runs it, `track` keeps it aligned with a flow applied by someone else (inactive
    controller), `reset` is a bumpless start from a given output. Non-finite inputs and dt <= 0
    raise ValueError and leave the state untouched, so the output is never NaN.
    """

    def __init__(self, params, min_flow_kg_s, max_flow_kg_s):
        if not min_flow_kg_s < max_flow_kg_s:
            raise ValueError(f'output limits ({min_flow_kg_s}, {max_flow_kg_s}) are inverted')
        self.params = params
        self.output_limits = (float(min_flow_kg_s), float(max_flow_kg_s))
        self.integral_kg_s = 0.0
        self.p_term = self.d_term = 0.0
        self.saturated = False
        self._previous_k = 0.0
        self._filtered = 0.0
        self._has_previous = False

    @property
    def params(self):
        """The PidParams in force."""
        return self._params

    @params.setter
    def params(self, params):
        if not isinstance(params, PidParams):
            raise TypeError('params must be a PidParams')
        _validate_pid(params, 'pid')
        self._params = params
        self._mode = ANTI_WINDUP_MODES.index(params.anti_windup)

    def _inputs(self, target_k, temperature_k, dt_s, feedforward_kg_s):
        for name, value in (('target_k', target_k), ('temperature_k', temperature_k),
                            ('dt_s', dt_s), ('feedforward_kg_s', feedforward_kg_s)):
            _check(name, value)
        if dt_s <= 0:
            raise ValueError(f'dt_s = {dt_s!r} must be > 0')

    def update(self, target_k, temperature_k, dt_s, feedforward_kg_s=0.0):
        """Compute the flow command for this step."""
        self._inputs(target_k, temperature_k, dt_s, feedforward_kg_s)
        p = self._params
        (output, self.integral_kg_s, self._filtered, self.p_term, self.d_term,
         self.saturated) = pid_step(
            self.integral_kg_s, self._previous_k, self._filtered, self._has_previous, target_k,
            temperature_k, feedforward_kg_s, dt_s, p.kp_kg_k_s, p.ki_kg_k_s2, p.kd_kg_k,
            p.derivative_filter_s, self._mode, p.tracking_time_s, *self.output_limits)
        self._previous_k, self._has_previous = temperature_k, True
        return output

    def track(self, applied_kg_s, target_k, temperature_k, dt_s, feedforward_kg_s=0.0):
        """While inactive: align the state so the next output equals the applied flow."""
        self._inputs(target_k, temperature_k, dt_s, feedforward_kg_s)
        _check('applied_kg_s', applied_kg_s)
        p = self._params
        self.integral_kg_s, self._filtered = pid_track(
            applied_kg_s, self._previous_k, self._filtered, self._has_previous, target_k,
            temperature_k, feedforward_kg_s, dt_s, p.kp_kg_k_s, p.kd_kg_k, p.derivative_filter_s)
        self.p_term = p.kp_kg_k_s * (target_k - temperature_k)
        self.d_term = p.kd_kg_k * self._filtered
        self.saturated = False
        self._previous_k, self._has_previous = temperature_k, True
        return applied_kg_s

    def reset(self, output_kg_s, target_k, temperature_k, feedforward_kg_s=0.0):
        """Bumpless start: the first update continues from `output_kg_s` (derivative restarts)."""
        for name, value in (('output_kg_s', output_kg_s), ('target_k', target_k),
                            ('temperature_k', temperature_k), ('feedforward_kg_s', feedforward_kg_s)):
            _check(name, value)
        self._filtered = 0.0
        self.integral_kg_s = output_kg_s - feedforward_kg_s - self._params.kp_kg_k_s * (target_k - temperature_k)
        self._previous_k, self._has_previous = temperature_k, True

    @property
    def components(self):
        """(P, I, D) contributions of the last step, kg/s."""
        return self.p_term, self.integral_kg_s, self.d_term
