"""Child processes of the launcher: one process group, parent-death signal, reaper, ordered stop.

Every child runs `setpgid` into the group of the first child and `prctl(PR_SET_PDEATHSIG,
SIGTERM)` before exec, so a SIGKILLed launcher still takes its nodes down (rclpy turns SIGTERM
into a clean shutdown, the recorder closes its bag). Output goes to one log file per node.

A node stuck where SIGTERM cannot end it (inside the middleware, say) must not outlive the
launcher either: with the first child the launcher starts a reaper, a small process (no rclpy)
in its own session that holds the read end of a pipe only the launcher writes to. The launcher's
death, however it dies, closes the pipe: the reaper sees EOF, gives the group GRACE_S to end
cleanly (woken by each member's exit through a pidfd, no polling), then SIGKILLs what is left,
raises the dying processes to its real-time priority so that their exit (unmapping their
memory) is not queued behind other load, and exits once they are gone. One still there after
DEMOTE_S goes back to SCHED_OTHER at nice -20: an exit that waits in the kernel for a
lower-priority task on its CPU must not hold that CPU at real-time priority. The pipe closes
only at the end of the launcher's own exit, so the reaper also looks at the launcher ten times
a second: a pending SIGKILL raises the launcher's threads the same way (demoted after
DEMOTE_S too). It runs at SCHED_FIFO REAPER_PRIORITY where permitted: neither the nodes'
shutdown at their ladder's priorities nor other load delays it.
That bound needs neither the GIL nor rclpy's signal handling of any node.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from thermal_mgmt.realtime import MAX_PRIORITY, set_parent_death_signal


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


GRACE_S = 1.0   # after the launcher's death: clean SIGTERM shutdown, then SIGKILL
DEMOTE_S = 1.0  # a raised dying process still there after this goes back to SCHED_OTHER
# the reaper all but sleeps until the launcher dies, then must run ahead of all it kills
REAPER_PRIORITY = MAX_PRIORITY

REAPER_CODE = """
import os, select, signal, sys, time
fd, group, priority = map(int, sys.argv[1:4])
grace, demote_s = map(float, sys.argv[4:6])
try:   # above every node where permitted: their shutdown and other load must not delay the kill
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
except OSError:
    pass


def members():
    # pids of the group's live members (zombies wait for init to reap them)
    out = []
    for pid in os.listdir('/proc'):
        try:
            with open(f'/proc/{pid}/stat', 'rb') as f:
                fields = f.read().rsplit(b')', 1)[1].split()
        except (OSError, IndexError, ValueError):
            continue
        if int(fields[2]) == group and fields[0] != b'Z':
            out.append(int(pid))
    return out


def exited(pids, timeout):
    # True once every one of pids has exited (woken by each exit: pidfds), False at the timeout
    poll, left = select.poll(), 0
    for pid in pids:
        try:
            poll.register(os.pidfd_open(pid), select.POLLIN)
            left += 1
        except OSError:   # gone already
            pass
    end = time.monotonic() + timeout
    while left:
        ready = poll.poll(max(end - time.monotonic(), 0) * 1e3)
        if not ready:
            return False
        for pidfd, _ in ready:
            poll.unregister(pidfd)
            left -= 1
    return True


def raise_to(pid, prio):
    # every thread of pid to SCHED_FIFO prio: a dying process's exit runs ahead of other load
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(prio))
    except OSError:
        pass


def demote(pid):
    # back to SCHED_OTHER at nice -20: an exit that spins in the kernel waiting for work of a
    # lower-priority task on its CPU (d_invalidate did, for 19 minutes) lets that task run
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
            os.setpriority(os.PRIO_PROCESS, int(tid), -20)
    except OSError:
        pass


def sigkill_pending(pid):
    # a SIGKILL not yet acted on: the process dies, but its exit (unmapping its memory) may wait
    # for a CPU, and only its end closes the pipe
    try:
        with open(f'/proc/{pid}/status', 'rb') as f:
            for line in f:
                if line.startswith((b'SigPnd:', b'ShdPnd:')) \
                        and int(line.split()[1], 16) >> (signal.SIGKILL - 1) & 1:
                    return True
    except OSError:
        pass
    return False


launcher, raised = os.getppid(), None
pipe = select.poll()
pipe.register(fd, select.POLLIN)
while True:
    if pipe.poll(100):
        if not os.read(fd, 64):   # EOF: the launcher is gone (nothing else is ever written)
            break
    elif raised is None and sigkill_pending(launcher):
        raise_to(launcher, priority - 1)
        raised = time.monotonic()
    elif raised and time.monotonic() - raised > demote_s:
        demote(launcher)
        raised = 0.0   # done: neither raised nor demoted again
end = time.monotonic() + grace
while True:
    pids = members()   # again after each wait: a member may have started another process
    if not pids:
        sys.exit(0)
    if not exited(pids, end - time.monotonic()):
        break
try:
    os.killpg(group, signal.SIGKILL)
except ProcessLookupError:
    sys.exit(0)
killed = members()
for pid in killed:   # each still has to run its exit
    raise_to(pid, priority - 1)
if not exited(killed, demote_s):
    for pid in members():
        demote(pid)
"""


def start_reaper(group, grace_s=GRACE_S):
    """Start the reaper of process group `group`; returns (process, write end of its pipe).

    Keep the write end open for as long as the group may live; closing it (or dying) starts
    the reaper's grace period.
    """
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen([sys.executable, '-S', '-c', REAPER_CODE, str(read_fd), str(group),
                                 str(REAPER_PRIORITY), str(grace_s), str(DEMOTE_S)],
                                pass_fds=(read_fd,),
                                start_new_session=True, stdin=subprocess.DEVNULL)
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
