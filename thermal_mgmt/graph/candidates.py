"""The built-in candidate controllers: their names, nodes and topics (one home, no ROS import).

`CONTROLLERS` are the laws `run --controller` and the offline model share; `CANDIDATES` adds the
graph's own `anticyclical` PID (a PID candidate with its own coasting target). The manager, the
plan and the CLI read the names from here.
"""

# what `run --controller` accepts and `simulate --strategy` computes offline
CONTROLLERS = ('mechanical', 'feedforward', 'pid', 'ff_pid')
# every built-in candidate the graph can start
CANDIDATES = CONTROLLERS + ('anticyclical',)
# candidate -> (node name, module under thermal_mgmt.nodes, class, extra node parameters)
CANDIDATE_NODES = {
    'mechanical': ('mechanical_pump', 'mechanical_pump', 'MechanicalPump', {}),
    'feedforward': ('feedforward_controller', 'feedforward_controller', 'FeedforwardController',
                    {}),
    'pid': ('pid_controller', 'pid_controller', 'PidController', {'candidate': 'pid'}),
    'ff_pid': ('ff_pid_controller', 'pid_controller', 'PidController',
               {'candidate': 'ff_pid', 'use_feedforward': True}),
    'anticyclical': ('anticyclical_controller', 'pid_controller', 'PidController',
                     {'candidate': 'anticyclical'}),
}
# candidates that need the feed-forward node's nominal flow or candidate command
USES_FEEDFORWARD = ('feedforward', 'ff_pid')


def calibrated_ratio(config, lap, laps=None):
    """The mechanical ratio (kg/s per rpm) whose lap maximum is reference_max_temperature_k."""
    from thermal_mgmt.model.simulate import Simulator
    sim = Simulator(config, lap, config.control.period_s, laps)
    return sim.mechanical_ratio(config.control.reference_max_temperature_k)
