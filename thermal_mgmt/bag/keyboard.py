"""Playback keys from a terminal, for the bag player (`thermal-mgmt play`)."""
import os


class Keyboard:
    """Playback keys from a terminal on stdin (context manager; inert if stdin is no TTY).

    The terminal is put in cbreak mode (keys without Enter, no echo) and restored on exit.
    `poll()` returns the actions typed since the last call: 'toggle', 'faster', 'slower',
    'next'.
    """

    _KEYS = {b' ': 'toggle', b'\x1b[A': 'faster', b'\x1b[B': 'slower', b'\x1b[C': 'next'}

    def __init__(self, stream=None):
        import sys
        self.stream = stream or sys.stdin
        self.active = False
        self._saved = None

    def __enter__(self):
        import termios
        import tty
        try:
            if self.stream.isatty():
                fd = self.stream.fileno()
                self._saved = termios.tcgetattr(fd)
                tty.setcbreak(fd)
                self.active = True
        except (OSError, ValueError, termios.error):
            self.active = False
        return self if self.active else None

    def __exit__(self, *exc):
        if self._saved is not None:
            import termios
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None
        self.active = False

    def poll(self):
        """Actions of the keys pressed since the last call (never blocks)."""
        import select
        fd = self.stream.fileno()
        data = b''
        while select.select([fd], [], [], 0)[0]:
            chunk = os.read(fd, 64)
            if not chunk:
                break
            data += chunk
        actions = []
        while data:
            for key, action in self._KEYS.items():
                if data.startswith(key):
                    actions.append(action)
                    data = data[len(key):]
                    break
            else:
                data = data[1:]
        return actions

