# Process layout (`thermal-mgmt run --processes lockstep`): a YAML list of groups of node names,
# one process per group (like ROS 2 composition containers); the group that names
# graph_launcher (the launcher's own node) runs in the launcher's process. Every node of a run
# must be in a group; nodes a run does not start (other candidates) are skipped.
# Lock-step: the control ring in the launcher's process (no step crosses a process), the
# recorder on the other core; the ring's publishers then write every message to the middleware
# for it, which costs the ring more than `single`'s recorder in the same process.
# A recorder starved by other load can fall more than the writers' 1000 samples behind this
# ring and lose samples: the run then reports the short bag and is not ok (docs/graph_layer.md).
- [graph_launcher, lap_player, engine_plant, controller_manager, pump_actuator,
   feedforward_controller, mechanical_pump, pid_controller, ff_pid_controller,
   anticyclical_controller]
- [recorder]
