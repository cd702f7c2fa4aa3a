# Node sections of the graph (ROS 2 params-file; the model itself is config/thermal_mgmt.yaml).
# `thermal-mgmt run` merges: the model's `/**` section, these sections, the run's options.
# Every node also has: lockstep (bool, set by run), wait_for_start (bool, set by run),
# diagnostics_period_s (wall s, 1.0), use_sim_time (set by run for --rate > 1 and --lockstep).
lap_player:
  ros__parameters:
    lookahead_steps: 40           # lock-step: operating points sent ahead of the plant, in bursts
                                  # (> 2x the plant's clock_every_steps, which run sets to 10)
controller_manager:
  ros__parameters:
    fallback: mechanical          # watchdog target when the active controller goes silent
    watchdog_periods: 3.0         # silence (control periods, node clock) before the fallback
    lockstep_timeout_s: 0.5       # the same in lock-step, on wall time
    discovery_period_s: 1.0       # wall s between scans for external /controller/<name>/flow_command
pump_actuator:
  ros__parameters:
    command_timeout_periods: 6.0  # silence before fail-safe (ramp to max flow); > the manager watchdog
    lockstep_timeout_s: 1.0       # > the manager's 0.5 s: its fallback answers first (the pump's
                                  # fail-safe steps on wall time would add steps to the lock-step run)
# The PID nodes' anti-windup is the model's `control.pid.anti_windup` (config/thermal_mgmt.yaml,
# the paper's `none`), as for `simulate`: the same command line gives the same lap offline and
# in the graph. On a rig, where a long saturation (infeasible target, pump fail-safe, start-up)
# winds an integral without anti-windup up for minutes, choose `run --anti-windup conditional`
# (freezes the integral while it would push further into saturation; no tuning constant):
# docs/control.md, "Anti-windup".
pid_controller:
  ros__parameters:
    input_timeout_periods: 3.0    # temperature older than this: STALE, not fresh
ff_pid_controller:
  ros__parameters:
    input_timeout_periods: 3.0
anticyclical_controller:
  ros__parameters:
    input_timeout_periods: 3.0
    control:
      target_coasting_k: 420.0    # anticyclical: a higher target while coasting
recorder:
  ros__parameters:
    discovery_period_s: 0.2
