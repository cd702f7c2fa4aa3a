"""One progress line on stderr for long commands (`play`, `replay`, non-real-time `run`).

On a terminal the line is rewritten in place (carriage return) at most `tty_period_s` apart; to
a file or pipe a full line is written every `log_period_s`, so logs stay readable.
"""
import sys
import time


class ProgressLine:
    """`update(text)` as often as convenient; `finish()` ends the line on a terminal."""

    def __init__(self, stream=None, *, tty_period_s=0.25, log_period_s=5.0, enabled=True):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.period_s = tty_period_s if self.tty else log_period_s
        self._next = 0.0
        self._width = 0
        self._shown = False

    def due(self, now=None):
        """True if an update now would be written (lets callers skip building the text)."""
        now = time.monotonic() if now is None else now
        return self.enabled and now >= self._next

    def update(self, text, force=False):
        """Show `text` if the period has passed (or `force`)."""
        now = time.monotonic()
        if not self.enabled or (not force and now < self._next):
            return
        self._next = now + self.period_s
        if self.tty:
            pad = ' ' * max(self._width - len(text), 0)
            self.stream.write(f'\r{text}{pad}')
            self._width = len(text)
        else:
            self.stream.write(text + '\n')
        self.stream.flush()
        self._shown = True

    def finish(self):
        """End the in-place line (a newline on a terminal once something was shown)."""
        if self.tty and self._shown:
            self.stream.write('\n')
            self.stream.flush()
        self._shown = False
