# Process layout (`thermal-mgmt run --processes plant_pump`): a YAML list of groups of node
# names, one process per group. The plant and the pump share a process (with the lap player and
# the manager); every controller and the recorder run on their own. A lock-step step crosses two
# processes (plant -> controller -> manager), not four.
- [lap_player, engine_plant, controller_manager, pump_actuator]
- [feedforward_controller]
- [mechanical_pump]
- [pid_controller]
- [ff_pid_controller]
- [anticyclical_controller]
- [recorder]
