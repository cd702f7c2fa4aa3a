"""A graph split across launchers or replaced in part by hardware: `run --without / --only`.

    split = GraphSplit(planned_names, without=['pump_actuator'])
    split.local        # the nodes this launcher starts
    split.expected     # the nodes whose names the start gate waits for (local or remote)
    split.gives_start  # this launcher says go (it runs the plant, the graph's clock)

`--without NODE,...`: hardware (or anything not ours) takes those nodes' place. Their topics are
still expected, with as many publishers and subscribers as the node had, so the start waits for
the hardware; their names and readiness reports are not (hardware has neither).
`--only NODE,...`: this launcher starts only those; another launcher, with the same options,
starts the rest (`--without` those, or `--only` the complement). Every node, local or remote, is
waited for by name, endpoints and readiness report, so both launchers start the same graph.
Both options together: start only these, hardware has those, another launcher the rest.
One start gate: the launcher that runs the engine plant says go; the other waits for it.

Both need real time (rate 1): in lock-step every node of the ring must answer each step (a
node outside our launcher cannot be driven step by step), and sim time runs faster than
hardware can.

A side lost (its host gone): the pump's side keeps the pump actuator's own watchdog (no command
for `command_timeout_periods` -> fail-safe, full flow). The plant's side has
`control.flow_watch.FlowWatch`: no pump answer for FLOW_LOST_PERIODS consecutive periods -> the
pump is lost; the plant then steps with the flow the pump's fail-safe drives (its maximum), says
so on /diagnostics (ERROR, `pump_lost`), and takes the pump's answers again as soon as they come
back.
"""
from thermal_mgmt import topics
from thermal_mgmt.errors import UserError

GATE_NODE = topics.ENGINE_PLANT_NODE


class GraphSplit:
    """Which planned nodes this launcher starts and which it waits for (no ROS here)."""

    def __init__(self, planned, without=(), only=(), lockstep=False, rate=1.0):
        planned = list(planned)
        without, only = list(without or ()), list(only or ())
        if both := sorted(set(without) & set(only)):
            raise UserError(f'{",".join(both)}: in --without and --only (hardware or here?)')
        for option, names in (('--without', without), ('--only', only)):
            if unknown := [n for n in names if n not in planned]:
                raise UserError(f'{option} {",".join(unknown)}: not a node of this graph '
                                f'(allowed: {", ".join(planned)})')
        if (without or only) and lockstep:
            raise UserError(f'{"--without" if without else "--only"} with --lockstep: lock-step '
                            'needs every node of the ring to answer each step from this '
                            'launcher; run in real time (--rate 1) or start the whole graph here')
        if (without or only) and rate not in (None, 1.0):
            raise UserError(f'{"--without" if without else "--only"} with --rate {rate:g}: a '
                            'split graph runs in real time (--rate 1)')
        self.hardware = without
        self.local = [n for n in planned if n not in without and (not only or n in only)]
        if not self.local:
            raise UserError('--without leaves no node to start here')
        self.expected = [n for n in planned if n not in without]
        self.gives_start = GATE_NODE in self.local or GATE_NODE in without

    @property
    def complete(self):
        """True if this launcher starts every planned node itself."""
        return self.local == self.expected and not self.hardware
