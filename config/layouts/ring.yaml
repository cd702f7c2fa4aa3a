# Process layout (`thermal-mgmt run --processes ring`): a YAML list of groups of node names, one
# process per group (like ROS 2 composition containers). Every node of a run must be in a group;
# names of nodes a run does not start (other candidates) are skipped.
# The control ring in one process, the recorder in another: in lock-step a step crosses no
# process, and the recorder works on the other core.
- [lap_player, engine_plant, controller_manager, pump_actuator, feedforward_controller,
   mechanical_pump, pid_controller, ff_pid_controller, anticyclical_controller]
- [recorder]
