"""The paper's parallel PID kP + kI/s + kD*s with limits, anti-windup, start and handover.

`pid_step`, `pid_terms`, `pid_track` and `start_bias` are pure functions of floats (numba
compiles them for the offline loops); `Pid` wraps them for the nodes and the offline switch runs
with an API after simple-pid: one object, explicit dt, output limits.

Conventions: error = target - temperature (K); negative gains (hotter -> more flow); the integral
state is kept in output units (kg/s) so gain changes do not bump it; the derivative acts on the
measurement (no kick on a target change) through a first-order filter.

The start (docs/control.md, "The start"): a run starts with the integral at the controller's
bias, `start_bias`: m_0 (the reference flow) for a PID alone, 0 for a PID on top of the
feed-forward (the feed-forward is its operating point). The bias does not depend on the initial
temperature, so a P-only controller (kI = 0) is u = bias + kP e + kD d, a fixed documented bias,
and with kI < 0 the warm-up laps forget the start.

The handover (docs/control.md, "Switching"): an inactive PID `track`s the command applied at the
previous step. Its integral is set so that its own terms of that previous step (FF + P + D) plus
the integral equal that command, then it computes the terms of the current step. At its first
active step `take_over` does the same alignment with the last applied command and updates: its
first command is the last applied one plus the change of its own terms over one step (and the
integral's increment), and every term (P, I, D, FF) is continuous.
"""
import math

from thermal_mgmt.model.params import ANTI_WINDUP_MODES, PidParams, _validate_pid

NO_ANTI_WINDUP, CONDITIONAL, BACK_CALCULATION = 0, 1, 2


def anti_windup_code(name):
    """The integer code of an anti-windup mode name (for the compiled loops)."""
    return ANTI_WINDUP_MODES.index(name)


def start_bias(use_feedforward, initial_flow_kg_s):
    """The integral at the start of a run: m_0 for a PID alone, 0 on top of the feed-forward."""
    return 0.0 if use_feedforward else initial_flow_kg_s


def _derivative(temperature_k, previous_k, has_previous, filtered, dt_s, filter_s):
    # filtered + (raw - filtered) dt / (T_f + dt) with raw = -(T - T_prev) / dt, one division
    change = previous_k - temperature_k if has_previous else 0.0
    return filtered + (change - filtered * dt_s) / (filter_s + dt_s)


def pid_terms(previous_k, filtered_k_s, has_previous, target_k, temperature_k, dt_s, kp, kd,
              filter_s):
    """The P and D terms of a step and the new filtered derivative: (P, D, filtered)."""
    filtered = _derivative(temperature_k, previous_k, has_previous, filtered_k_s, dt_s, filter_s)
    return kp * (target_k - temperature_k), kd * filtered, filtered


def pid_step(integral_kg_s, previous_k, filtered_k_s, has_previous, target_k, temperature_k,
             feedforward_kg_s, dt_s, kp, ki, kd, filter_s, mode, tracking_time_s,
             min_flow_kg_s, max_flow_kg_s):
    """One PID update. Returns (output, integral, filtered derivative, P term, D term, saturated).

    The feed-forward flow is added inside the saturation, so anti-windup sees the total command.
    Modes: none (the paper's runs: the integral winds up freely), conditional integration
    (freeze the integral while it would push further into saturation), back-calculation
    (bleed the integral with (sat(v) - v) / T_t, v = FF + I + D: the integral path without the
    proportional term, so the integral never absorbs a large P term of a long saturation; with
    kI = 0 there is no integrator and the bias stays).
    """
    error_k = target_k - temperature_k
    p_term, d_term, filtered = pid_terms(previous_k, filtered_k_s, has_previous, target_k,
                                         temperature_k, dt_s, kp, kd, filter_s)
    increment = ki * error_k * dt_s
    unsaturated = feedforward_kg_s + p_term + integral_kg_s + increment + d_term
    output = min(max(unsaturated, min_flow_kg_s), max_flow_kg_s)
    saturated = output != unsaturated
    if mode == CONDITIONAL:
        if not ((unsaturated > max_flow_kg_s and increment > 0.0)
                or (unsaturated < min_flow_kg_s and increment < 0.0)):
            integral_kg_s += increment
    elif mode == BACK_CALCULATION and ki != 0.0:   # kI = 0: the integral is a fixed bias
        path = feedforward_kg_s + integral_kg_s + increment + d_term
        excess = min(max(path, min_flow_kg_s), max_flow_kg_s) - path
        integral_kg_s += increment + excess * dt_s / tracking_time_s
    else:
        integral_kg_s += increment
    return output, integral_kg_s, filtered, p_term, d_term, saturated


def pid_track(applied_kg_s, last_terms_kg_s, previous_k, filtered_k_s, has_previous, target_k,
              temperature_k, dt_s, kp, kd, filter_s):
    """While inactive: the integral that made `applied_kg_s` from the previous step's terms.

    `last_terms_kg_s` is FF + P + D of the step at which the applied command was computed.
    Returns (integral, P, D, filtered) with P, D of the current step.
    """
    integral = applied_kg_s - last_terms_kg_s
    p_term, d_term, filtered = pid_terms(previous_k, filtered_k_s, has_previous, target_k,
                                         temperature_k, dt_s, kp, kd, filter_s)
    return integral, p_term, d_term, filtered


def _check(name, value):
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r} is not finite')


class Pid:
    """A PID controller for the flow command (kg/s) from a temperature (K), simple-pid style.

    `start` sets the integral to a bias (the start of a run), `update` runs it, `track` keeps
    it aligned with a flow applied by someone else (inactive controller; see the module
    docstring). Non-finite inputs and dt <= 0 raise ValueError and leave the state untouched,
    so the output is never NaN.
    """

    def __init__(self, params, min_flow_kg_s, max_flow_kg_s):
        if not min_flow_kg_s < max_flow_kg_s:
            raise ValueError(f'output limits ({min_flow_kg_s}, {max_flow_kg_s}) are inverted')
        self.params = params
        self.output_limits = (float(min_flow_kg_s), float(max_flow_kg_s))
        self.integral_kg_s = 0.0
        self.p_term = self.d_term = self.feedforward_kg_s = 0.0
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

    def start(self, bias_kg_s):
        """Start of a run: integral = bias (see `start_bias`), derivative without history."""
        _check('bias_kg_s', bias_kg_s)
        self.integral_kg_s = float(bias_kg_s)
        self._filtered = 0.0
        self._has_previous = False
        self.p_term = self.d_term = self.feedforward_kg_s = 0.0

    def update(self, target_k, temperature_k, dt_s, feedforward_kg_s=0.0):
        """Compute the flow command for this step."""
        self._inputs(target_k, temperature_k, dt_s, feedforward_kg_s)
        p = self._params
        (output, self.integral_kg_s, self._filtered, self.p_term, self.d_term,
         self.saturated) = pid_step(
            self.integral_kg_s, self._previous_k, self._filtered, self._has_previous, target_k,
            temperature_k, feedforward_kg_s, dt_s, p.kp_kg_k_s, p.ki_kg_k_s2, p.kd_kg_k,
            p.derivative_filter_s, self._mode, p.tracking_time_s, *self.output_limits)
        self.feedforward_kg_s = feedforward_kg_s
        self._previous_k, self._has_previous = temperature_k, True
        return output

    def track(self, applied_kg_s, target_k, temperature_k, dt_s, feedforward_kg_s=0.0):
        """While inactive at step k: align to the command applied at step k - 1, return it.

        The integral becomes applied - (FF + P + D) of this controller's previous step (of
        this step on the first call, when there is no previous one), then P and D of step k
        are computed, so the first `update` after the switch continues without a jump.
        """
        self._inputs(target_k, temperature_k, dt_s, feedforward_kg_s)
        _check('applied_kg_s', applied_kg_s)
        p = self._params
        first = not self._has_previous
        last_terms = self.feedforward_kg_s + self.p_term + self.d_term
        self.integral_kg_s, self.p_term, self.d_term, self._filtered = pid_track(
            applied_kg_s, last_terms, self._previous_k, self._filtered, self._has_previous,
            target_k, temperature_k, dt_s, p.kp_kg_k_s, p.kd_kg_k, p.derivative_filter_s)
        self.feedforward_kg_s = feedforward_kg_s
        if first:
            self.integral_kg_s = applied_kg_s - feedforward_kg_s - self.p_term - self.d_term
        self.saturated = False
        self._previous_k, self._has_previous = temperature_k, True
        return applied_kg_s

    def take_over(self, applied_kg_s, target_k, temperature_k, dt_s, feedforward_kg_s=0.0):
        """First active step after tracking: align to the command applied at k - 1, update."""
        self._inputs(target_k, temperature_k, dt_s, feedforward_kg_s)
        _check('applied_kg_s', applied_kg_s)
        if self._has_previous:
            self.integral_kg_s = applied_kg_s - (self.feedforward_kg_s + self.p_term + self.d_term)
        return self.update(target_k, temperature_k, dt_s, feedforward_kg_s)

    @property
    def components(self):
        """(P, I, D) contributions of the last step, kg/s."""
        return self.p_term, self.integral_kg_s, self.d_term
