"""Real-time setup of a process as ros2_control does it: SCHED_FIFO, locked memory, CPU affinity.

Pure Linux (os, resource, ctypes; no ROS import), used by the node runtime and the launcher:

    setup = apply(Request(policy='auto', priority=50))    # every thread of this process
    setup.report()   # what the OS really gave: policy, priority, memory locked, affinity, threads

Policy `auto` uses SCHED_FIFO where permitted and otherwise keeps SCHED_OTHER with one warning
line (`GRANT_HINT`: why, and how to grant it); `on` raises UserError with that line when it is not
permitted (the CLI exits 2); `off` changes nothing. Memory is locked (mlockall, current and
future pages, each locked on its first touch) where permitted: once the process is warm no page
of it is evicted, so no control step waits for a page to come back.

Linux schedules threads, not processes: a thread inherits the policy of the thread that creates
it. `apply` sets every thread listed in /proc/self/task, so it also covers the middleware's
threads created before it (rclpy's DDS participant); threads created later inherit it.

Which node gets which priority (the ring's ladder) is the graph's policy:
`thermal_mgmt.graph.ladder`.
"""
import ctypes
import os
import resource
import threading
from dataclasses import dataclass

from thermal_mgmt.errors import UserError

POLICIES = ('auto', 'on', 'off')
DEFAULT_PRIORITY = 50
MIN_PRIORITY, MAX_PRIORITY = 1, 99   # SCHED_FIFO's range on Linux (0 is SCHED_OTHER's only)
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
_PR_SET_PDEATHSIG = 1
_CAP_IPC_LOCK, _CAP_SYS_NICE = 14, 23

GRANT_HINT = ('grant it with `@group - rtprio 99` and `@group - memlock unlimited` in '
              '/etc/security/limits.conf (log in again), or CAP_SYS_NICE and CAP_IPC_LOCK '
              '(`setcap cap_sys_nice,cap_ipc_lock+ep` on the interpreter)')

def tids_of(pid):
    """The thread ids of a process (none when it is gone)."""
    try:
        return [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return []


def check_priority(priority, where='--rt-priority'):
    """`priority` as an int in 0..99 (UserError otherwise)."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= 99:
        raise UserError(f'{where} {priority!r}: must be an integer in 0..99')
    return priority


def check_policy(policy, where='--realtime'):
    """`policy` if it is one of POLICIES (UserError otherwise)."""
    if policy not in POLICIES:
        raise UserError(f'{where} {policy!r}: allowed: {", ".join(POLICIES)}')
    return policy


def parse_cpus(text, where='--cpu-affinity'):
    """CPU list `0,2-3` -> sorted tuple of CPU numbers ('' -> (), no affinity change)."""
    text = (text or '').strip()
    if not text:
        return ()
    cpus = set()
    try:
        for part in text.split(','):
            low, _, high = part.partition('-')
            low, high = int(low), int(high or low)
            if low < 0 or high < low:
                raise ValueError
            cpus.update(range(low, high + 1))
    except ValueError:
        raise UserError(f'{where} {text!r}: a CPU list like 0,2-3') from None
    available = os.sched_getaffinity(0)
    if not cpus <= available:
        raise UserError(f'{where} {text!r}: CPUs {sorted(cpus - available)} are not available '
                        f'(this process may use {format_cpus(available)})')
    return tuple(sorted(cpus))


def format_cpus(cpus):
    """Sorted CPU numbers -> `0-1,3`."""
    cpus = sorted(cpus)
    runs, start = [], None
    for i, cpu in enumerate(cpus):
        if start is None:
            start = cpu
        if i + 1 == len(cpus) or cpus[i + 1] != cpu + 1:
            runs.append(str(start) if start == cpu else f'{start}-{cpu}')
            start = None
    return ','.join(runs)


def _capabilities():
    try:
        for line in open('/proc/self/status', 'rb'):
            if line.startswith(b'CapEff:'):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def fifo_permission(priority):
    """('' if SCHED_FIFO at `priority` is permitted, else why not), without changing anything.

    Probed for real in a short-lived thread (capabilities and rtprio limits are not the whole
    story: a cgroup without real-time runtime refuses too).
    """
    result = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append('')
        except OSError as exc:
            soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
            nice = bool(_capabilities() >> _CAP_SYS_NICE & 1)
            result.append(f'SCHED_FIFO {priority} not permitted ({exc.strerror}; rtprio limit '
                          f'{soft}, CAP_SYS_NICE {"yes" if nice else "no"})')
    thread = threading.Thread(target=probe, name='rt-probe')
    thread.start()
    thread.join()
    return result[0]


def thread_ids():
    """Thread ids of this process (/proc/self/task)."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [threading.get_native_id()]


def _thread_name(tid):
    try:
        with open(f'/proc/self/task/{tid}/comm', encoding='utf-8', errors='replace') as f:
            return f.read().strip()
    except OSError:
        return '?'


_POLICY_NAMES = {os.SCHED_OTHER: 'SCHED_OTHER', os.SCHED_FIFO: 'SCHED_FIFO',
                 os.SCHED_RR: 'SCHED_RR', getattr(os, 'SCHED_BATCH', 3): 'SCHED_BATCH',
                 getattr(os, 'SCHED_IDLE', 5): 'SCHED_IDLE'}


def thread_schedule(tid):
    """(policy name, priority) of one thread, read back from the kernel."""
    try:
        return (_POLICY_NAMES.get(os.sched_getscheduler(tid), 'unknown'),
                os.sched_getparam(tid).sched_priority)
    except OSError:
        return ('gone', 0)


def locked_kib():
    """VmLck of this process, KiB (memory mlock'ed)."""
    try:
        for line in open('/proc/self/status', 'rb'):
            if line.startswith(b'VmLck:'):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def set_parent_death_signal(sig):
    """prctl(PR_SET_PDEATHSIG, sig): the kernel sends `sig` when the parent thread exits."""
    try:
        _libc().prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def fallback_line(why):
    """The one warning line of `auto` where FIFO is not permitted."""
    return f'real-time scheduling: {why}; running SCHED_OTHER; {GRANT_HINT}'


@dataclass
class Request:
    """What a process asks for: policy auto|on|off, FIFO priority, memory lock, CPU list."""

    policy: str = 'auto'
    priority: int = DEFAULT_PRIORITY
    lock_memory: bool = True
    cpus: tuple = ()
    where: str = '--realtime'    # how the user named it (for messages)


@dataclass
class Setup:
    """The outcome of `apply`: what was asked, the warning (if any), and `report()`."""

    request: Request
    fifo: bool
    warning: str = ''

    def report(self):
        """What the OS really gives this process now (read back, not what was asked)."""
        tids = thread_ids()
        schedules = {tid: thread_schedule(tid) for tid in tids}
        policy, priority = schedules.get(os.getpid(), thread_schedule(0))
        fifo = sum(1 for p, _ in schedules.values() if p == 'SCHED_FIFO')
        return {'policy': policy, 'priority': priority,
                'memory_locked': locked_kib() > 0, 'locked_kib': locked_kib(),
                'cpu_affinity': format_cpus(os.sched_getaffinity(0)),
                'threads': len(tids), 'threads_fifo': fifo, 'nice': os.getpriority(
                    os.PRIO_PROCESS, 0)}

    def thread_table(self):
        """[(tid, name, policy, priority)] of every thread (to see which threads exist)."""
        return [(tid, _thread_name(tid), *thread_schedule(tid)) for tid in thread_ids()]


def apply(request):
    """Set up this process as asked (every thread); returns a Setup.

    `on` and not permitted: UserError (one line: why and how to grant it). `auto` and not
    permitted: SCHED_OTHER, Setup.warning says why (the caller prints it once).
    """
    check_policy(request.policy, request.where)
    priority = check_priority(request.priority, f'{request.where} priority')
    if request.cpus:
        os.sched_setaffinity(0, request.cpus)
        for tid in thread_ids():
            try:
                os.sched_setaffinity(tid, request.cpus)
            except OSError:
                pass
    if request.policy == 'off' or priority == 0:
        return Setup(request, fifo=False)
    why = fifo_permission(priority)
    if why:
        if request.policy == 'on':
            raise UserError(f'{request.where} on: {why}; {GRANT_HINT}')
        return Setup(request, fifo=False, warning=fallback_line(why))
    warnings = []
    # ONFAULT: pages are locked once touched, not all populated at once (every thread's 8 MiB
    # stack and the allocator's reserve made ~1 GB of locked memory per node process).
    if request.lock_memory and _libc().mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0:
        err = ctypes.get_errno()
        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        warnings.append(f'real-time scheduling: memory not locked ({os.strerror(err)}; memlock '
                        f'limit {soft} B); {GRANT_HINT}')
    set_threads(os.SCHED_FIFO, priority)
    return Setup(request, fifo=True, warning='; '.join(warnings))


def set_process(pid, policy, priority):
    """Give every thread of process `pid` `policy` at `priority` (its later threads inherit)."""
    done = 0
    for tid in tids_of(pid):
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
            done += 1
        except ProcessLookupError:
            pass
    return done


def set_threads(policy, priority):
    """Give every thread of this process `policy` at `priority`; returns how many were set.

    A thread that exits meanwhile is skipped.
    """
    return set_process(os.getpid(), policy, priority)


def restore():
    """Back to SCHED_OTHER (every thread) and unlock memory: tests and the in-process end."""
    set_threads(os.SCHED_OTHER, 0)
    _libc().munlockall()
