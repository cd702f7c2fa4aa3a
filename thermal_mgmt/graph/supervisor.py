"""Child processes of the launcher: one process group, parent-death signal, ordered stop.

Every child runs `setpgid` into the group of the first child and `prctl(PR_SET_PDEATHSIG,
SIGTERM)` before exec, so a SIGKILLed launcher still takes its nodes down (rclpy turns SIGTERM
into a clean shutdown, the recorder closes its bag). Output goes to one log file per node.
"""
import ctypes
import os
import signal
import subprocess
import time
from pathlib import Path

PR_SET_PDEATHSIG = 1


def _preexec(group, parent_pid, nice):
    def run():
        os.setpgid(0, group)
        if nice:
            try:
                os.nice(nice)     # negative: ahead of other load (needs privileges; else ignored)
            except OSError:
                pass
        try:
            ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except OSError:
            pass
        if os.getppid() != parent_pid:   # the launcher died before prctl took effect
            os._exit(1)
    return run


class Supervisor:
    """Spawns, watches and stops the node processes."""

    def __init__(self, log_dir):
        self.log_dir = Path(log_dir)
        self.children = {}
        self.group = 0
        self._reported = set()
        self._stopping = False

    def spawn(self, name, cmd, env, nice=0):
        """Start one node process (nice: priority adjustment, e.g. -5 for the control ring)."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f'{name}.log', 'wb')
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT,
                                preexec_fn=_preexec(self.group, os.getpid(), nice))
        log.close()
        if not self.group:
            self.group = proc.pid
        self.children[name] = proc
        return proc

    def pids(self):
        """{name: pid} of the children."""
        return {name: p.pid for name, p in self.children.items()}

    def poll_exited(self):
        """(name, exit code) of children that exited since the last call (not during stop)."""
        out = []
        if self._stopping:
            return out
        for name, proc in self.children.items():
            if name not in self._reported and proc.poll() is not None:
                self._reported.add(name)
                out.append((name, proc.returncode))
        return out

    def log_tail(self, name, lines=5):
        """The last lines of a node's log, one string."""
        try:
            text = (self.log_dir / f'{name}.log').read_text(errors='replace').strip().splitlines()
        except OSError:
            return ''
        return ' | '.join(text[-lines:])

    def _signal_wait(self, procs, sig, timeout_s):
        for p in procs:
            if p.poll() is None:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout_s
        for p in procs:
            try:
                p.wait(max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                pass
        return [p for p in procs if p.poll() is None]

    def stop(self, first=(), last=()):
        """SIGINT the nodes group by group (`first`, the others, `last`); escalate to SIGTERM, SIGKILL."""
        self._stopping = True
        named = set(first) | set(last)
        groups = ([p for n, p in self.children.items() if n in first],
                  [p for n, p in self.children.items() if n not in named],
                  [p for n, p in self.children.items() if n in last])
        for group in groups:
            left = self._signal_wait(group, signal.SIGINT, 5.0)
            left = self._signal_wait(left, signal.SIGTERM, 3.0)
            self._signal_wait(left, signal.SIGKILL, 2.0)
        if self.group:
            try:
                os.killpg(self.group, signal.SIGKILL)   # anything a node spawned
            except (ProcessLookupError, PermissionError):
                pass
