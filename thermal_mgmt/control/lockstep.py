"""The lock-step timing rules the plan and the nodes share.

In lock-step the ring runs as fast as it can: the plant sends /clock every
`CLOCK_EVERY_STEPS` steps and the lap player follows it, keeping `LOOKAHEAD_STEPS` operating
points ahead of the plant and refilling once half of them are used up. So the lookahead must
exceed twice the clock interval, or the plant waits for an operating point between two clocks.

Silence is measured on wall time there (sim time stands still while a node is silent): the
manager's watchdog falls back after `MANAGER_TIMEOUT_S`, the pump's own fail-safe only after
`PUMP_TIMEOUT_S`, which is longer so that the manager's fallback answers first.
"""
from thermal_mgmt.errors import UserError

# the plant sends /clock every this many steps (the lap player follows it)
CLOCK_EVERY_STEPS = 10
# operating points the lap player sends ahead of the plant (its parameter's default)
LOOKAHEAD_STEPS = 40
# wall s of silence of the active candidate before the manager's fallback
MANAGER_TIMEOUT_S = 0.5
# wall s without a command before the pump's fail-safe (> MANAGER_TIMEOUT_S)
PUMP_TIMEOUT_S = 1.0


def check_lookahead(steps, where, clock_every=CLOCK_EVERY_STEPS):
    """`steps` if it is a valid lookahead for this clock interval, else one UserError line."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps <= 2 * clock_every:
        raise UserError(f'{where} lookahead_steps {steps!r}: must be an integer > '
                        f'{2 * clock_every} (twice the lock-step /clock interval in steps)')
    return steps
