"""Numbers in the studies' option values (START:STOP:STEP, A:B, FULL:COASTING)."""
import math
import re

from thermal_mgmt.errors import UserError

_NUMBER = r'[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?'


def parse_number(text, what):
    """`text` as a finite float; UserError naming `what` otherwise."""
    if not re.fullmatch(_NUMBER, text.strip()):
        raise UserError(f'{what}: "{text}" is not a number')
    value = float(text)
    if not math.isfinite(value):
        raise UserError(f'{what}: "{text}" is not finite')
    return value
