# The nodes of launch/hil.launch.py and the start gate it runs, generated from the plan of
# `thermal-mgmt run` by `python -m thermal_mgmt.graph.launch_file > launch/hil_graph.yaml`
# (do not edit: test/test_ros_tools_launch.py fails when this file and the plan differ).
# A parameter value {config: FILE} is the installed package's config/FILE.
nodes:
- name: lap_player
  executable: lap_player
  parameters:
    lockstep: false
    steps: 34200
    wait_for_start: true
    lap_file:
      config: default_lap.csv
    realtime: auto
    rt_priority: 48
    cpu_affinity: ''
- name: engine_plant
  executable: engine_plant
  parameters:
    lockstep: false
    steps: 34200
    wait_for_start: true
    rate: 1.0
    publish_clock: false
    answer_timeout_s: 0.0
    clock_every_steps: 1
    plant: lumped
    lap_file:
      config: default_lap.csv
    realtime: auto
    rt_priority: 60
    cpu_affinity: ''
- name: controller_manager
  executable: controller_manager
  parameters:
    lockstep: false
    candidates:
    - mechanical
    - feedforward
    - pid
    - ff_pid
    - anticyclical
    active: mechanical
    fallback: mechanical
    realtime: auto
    rt_priority: 54
    cpu_affinity: ''
- name: pump_actuator
  executable: pump_actuator
  parameters:
    lockstep: false
    steps: 34200
    wait_for_start: true
    realtime: auto
    rt_priority: 56
    cpu_affinity: ''
- name: feedforward_controller
  executable: feedforward_controller
  parameters:
    lockstep: false
    publish_candidate: true
    control.target_k: 407.0
    control.target_coasting_k: 407.0
    realtime: auto
    rt_priority: 52
    cpu_affinity: ''
- name: mechanical_pump
  executable: mechanical_pump
  parameters:
    lockstep: false
    ratio_kg_s_rpm: 0.00016275455463359302
    realtime: auto
    rt_priority: 52
    cpu_affinity: ''
- name: pid_controller
  executable: pid_controller
  parameters:
    lockstep: false
    candidate: pid
    control.pid.anti_windup: none
    control.target_k: 407.0
    control.target_coasting_k: 407.0
    realtime: auto
    rt_priority: 52
    cpu_affinity: ''
- name: ff_pid_controller
  executable: pid_controller
  parameters:
    lockstep: false
    candidate: ff_pid
    use_feedforward: true
    control.pid.anti_windup: none
    control.target_k: 407.0
    control.target_coasting_k: 407.0
    realtime: auto
    rt_priority: 52
    cpu_affinity: ''
- name: anticyclical_controller
  executable: pid_controller
  parameters:
    control.target_coasting_k: 420.0
    control.pid.anti_windup: none
    lockstep: false
    candidate: anticyclical
    realtime: auto
    rt_priority: 52
    cpu_affinity: ''
gate:
- run
- --controller
- mechanical
- --only
- recorder
- --without
- lap_player,engine_plant,controller_manager,pump_actuator,feedforward_controller,mechanical_pump,pid_controller,ff_pid_controller,anticyclical_controller
