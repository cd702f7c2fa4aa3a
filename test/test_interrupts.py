"""interrupts.Deferred: a signal is a request that `check()` raises; a second raises at once."""
import os
import signal

import pytest

from thermal_mgmt.interrupts import Deferred


def test_a_signal_is_raised_at_the_check_not_where_it_lands():
    before = signal.getsignal(signal.SIGINT)
    with Deferred() as stop:
        stop.check()                          # nothing came: nothing raised
        os.kill(os.getpid(), signal.SIGINT)   # handled before kill returns to Python code
        assert stop.requested == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):
            stop.check()
        with pytest.raises(KeyboardInterrupt):   # asked twice: at once, from the handler
            os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGINT) is before
