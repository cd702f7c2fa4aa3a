"""The control ring's priority ladder: which node of the graph runs at which SCHED_FIFO priority.

The rule of fixed-priority real-time systems: the time source highest (the plant's tick), then
each stage of the path from sensor to actuator in the order a step needs them, the work that is
not on a step's critical path below, and the recorder and the launcher below the whole ring
(they have no deadline, only a queue). The Linux calls are `thermal_mgmt.realtime`'s.
"""
import os

from thermal_mgmt import topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.realtime import (
    GRANT_HINT,
    MAX_PRIORITY,
    MIN_PRIORITY,
    check_policy,
    check_priority,
    fallback_line,
    fifo_permission,
    parse_cpus,
    set_process,
    set_threads,
    thread_ids,
    tids_of,
)

# Offsets from --rt-priority, highest first. The plant's timer is the clock of the ring; the pump,
# the manager and the controllers are the path from T_k to m_{k+1} (one hop after the other, so
# the later hop must not wait behind an earlier node's next step); the lap player runs ahead of
# the plant (op_{k+1} on T_k: a step of slack) and the feed-forward only informs ff_pid.
LADDER = {
    topics.ENGINE_PLANT_NODE: 10,
    topics.PUMP_NODE: 6,
    topics.MANAGER_NODE: 4,
    topics.PID_NODE: 2, topics.FF_PID_NODE: 2, topics.ANTICYCLICAL_NODE: 2,
    topics.MECHANICAL_NODE: 2, topics.FEEDFORWARD_NODE: 2,
    topics.LAP_PLAYER_NODE: -2,
}
OFF_RING = (topics.RECORDER_NODE,)
# The recorder and the launcher read what the ring writes: at normal priority, preempted by other
# load, they lag; below the whole ring they never delay it (see place_off_ring).
OFF_RING_OFFSET = -20


def place_off_ring(pids, base, ring_cpus=''):
    """The recorder and launcher processes `pids`: SCHED_FIFO below the ring, off its CPUs.

    Below the ring, above other load: they keep up (the recorder loses nothing) and never delay
    a ring node. Off the ring's CPUs (when the ring has an affinity and CPUs are left): the
    kernel here is not preemptible (PREEMPT_NONE), so a ring node woken on the CPU where the
    recorder is inside a write() waits for it to finish (measured: a 4-6 ms late tick every
    100 ms, at each flush of the recorder, with both on any CPU).
    """
    priority = min(max(base + OFF_RING_OFFSET, MIN_PRIORITY), MAX_PRIORITY)
    if os.getpid() in pids:
        _placed.append(os.sched_getaffinity(0))
    ring = set(parse_cpus(ring_cpus))
    others = tuple(sorted(os.sched_getaffinity(0) - ring)) if ring else ()
    for pid in pids:
        set_process(pid, os.SCHED_FIFO, priority)
        if others:
            for tid in tids_of(pid):
                try:
                    os.sched_setaffinity(tid, others)
                except OSError:
                    pass
    return priority


_placed = []   # this process's CPUs before place_off_ring moved it


def leave_off_ring():
    """Undo place_off_ring for this process: SCHED_OTHER on its former CPUs."""
    if not _placed:
        return
    cpus = _placed.pop()
    set_threads(os.SCHED_OTHER, 0)
    for tid in thread_ids():
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:
            pass


def ladder_priority(node_name, base):
    """The SCHED_FIFO priority of a ring node for --rt-priority `base` (clipped to 1..99)."""
    return min(max(base + LADDER.get(node_name, 0), MIN_PRIORITY), MAX_PRIORITY)


def resolve(policy, base_priority, where='--realtime'):
    """(on|off for the ring's nodes, warning line or '') of a run's policy, checked once.

    The highest rung of the ladder is probed; `on` and not permitted raises UserError.
    """
    check_policy(policy, where)
    check_priority(base_priority)
    if policy == 'off' or base_priority == 0:
        return 'off', ''
    why = fifo_permission(ladder_priority(topics.ENGINE_PLANT_NODE, base_priority))
    if not why:
        return 'on', ''
    if policy == 'on':
        raise UserError(f'{where} on: {why}; {GRANT_HINT}')
    return 'off', fallback_line(why)


def node_parameters(node_name, policy, base_priority, cpus=''):
    """The real-time ROS parameters of one node of a run (the recorder: off)."""
    off_ring = node_name in OFF_RING     # set up from outside: place_off_ring
    return {'realtime': 'off' if off_ring else policy,
            'rt_priority': 0 if off_ring else ladder_priority(node_name, base_priority),
            'cpu_affinity': cpus or ''}


