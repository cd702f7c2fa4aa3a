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
# The running PID nodes default to conditional integration (offline `simulate` keeps the
# paper's `none`): on a rig a long saturation (infeasible target, pump fail-safe, start-up)
# would otherwise wind the integral up without bound and take minutes to unwind. Conditional
# integration freezes it while it would push further into saturation and has no tuning
# constant. On the default lap (FF + PID at 407 K) it gives 405.66 K, std 2.53 K, 27.5 W;
# back-calculation (now tracking FF + I + D, T_t 0.3 s) gives 405.76 K, std 2.61 K, 27.7 W;
# `none` 407.00 K, std 2.70 K, 23.5 W (docs/control.md, "Anti-windup").
# `thermal-mgmt run --anti-windup none` reproduces the paper.
pid_controller:
  ros__parameters:
    input_timeout_periods: 3.0    # temperature older than this: STALE, not fresh
    control:
      pid:
        anti_windup: conditional
ff_pid_controller:
  ros__parameters:
    input_timeout_periods: 3.0
    control:
      pid:
        anti_windup: conditional
anticyclical_controller:
  ros__parameters:
    input_timeout_periods: 3.0
    control:
      target_coasting_k: 420.0    # anticyclical: a higher target while coasting
      pid:
        anti_windup: conditional
recorder:
  ros__parameters:
    discovery_period_s: 0.2
