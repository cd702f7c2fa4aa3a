"""Child processes of the launcher: one process group, parent-death signal, reaper, ordered stop.

Every child runs `setpgid` into the group of the first child and `prctl(PR_SET_PDEATHSIG,
SIGTERM)` before exec, so a SIGKILLed launcher still takes its nodes down (rclpy turns SIGTERM
into a clean shutdown, the recorder closes its bag). Output goes to one log file per node.

A node stuck where SIGTERM cannot end it (inside the middleware, say) must not outlive the
launcher either: with the first child the launcher starts a reaper, a small process (no rclpy)
in its own session that holds the read end of a pipe only the launcher writes to. The launcher's
death, however it dies, closes the pipe: the reaper sees EOF, gives the group GRACE_S to end
cleanly, then SIGKILLs what is left, and exits. That bound needs neither the GIL nor rclpy's
signal handling of any node.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from thermal_mgmt.realtime import set_parent_death_signal


def _preexec(group, parent_pid, nice):
    def run():
        os.setpgid(0, group)
        if nice:
            try:
                os.nice(nice)     # negative: ahead of other load (needs privileges; else ignored)
            except OSError:
                pass
        set_parent_death_signal(signal.SIGTERM)
        if os.getppid() != parent_pid:   # the launcher died before prctl took effect
            os._exit(1)
    return run


GRACE_S = 2.0   # after the launcher's death: clean SIGTERM shutdown, then SIGKILL

_REAPER = """
import os, signal, sys, time
fd, group, grace = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
try:   # lowest real-time priority where permitted: other load must not delay the kill
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
except OSError:
    pass


def alive():
    # a member of the group that is not a zombie (zombies wait for init to reap them)
    for pid in os.listdir('/proc'):
        try:
            with open(f'/proc/{pid}/stat', 'rb') as f:
                fields = f.read().rsplit(b')', 1)[1].split()
        except (OSError, IndexError, ValueError):
            continue
        if int(fields[2]) == group and fields[0] != b'Z':
            return True
    return False


while os.read(fd, 64):
    pass
end = time.monotonic() + grace
while time.monotonic() < end:
    if not alive():
        sys.exit(0)
    time.sleep(0.02)
try:
    os.killpg(group, signal.SIGKILL)
except ProcessLookupError:
    pass
"""


def start_reaper(group, grace_s=GRACE_S):
    """Start the reaper of process group `group`; returns (process, write end of its pipe).

    Keep the write end open for as long as the group may live; closing it (or dying) starts
    the reaper's grace period.
    """
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen([sys.executable, '-S', '-c', _REAPER, str(read_fd), str(group),
                                 str(grace_s)], pass_fds=(read_fd,), start_new_session=True,
                                stdin=subprocess.DEVNULL)
    finally:
        os.close(read_fd)
    return proc, write_fd


class Supervisor:
    """Spawns, watches and stops the node processes."""

    def __init__(self, log_dir):
        self.log_dir = Path(log_dir)
        self.children = {}
        self.group = 0
        self._reported = set()
        self._stopping = False
        self.reaper = self._reaper_pipe = None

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
            self.reaper, self._reaper_pipe = start_reaper(self.group)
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
        """SIGINT the nodes group by group (`first`, others, `last`); then SIGTERM, SIGKILL."""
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
        if self._reaper_pipe is not None:   # the group is gone: the reaper ends at once
            os.close(self._reaper_pipe)
            self._reaper_pipe = None
            try:
                self.reaper.wait(GRACE_S + 1.0)
            except subprocess.TimeoutExpired:
                self.reaper.kill()
