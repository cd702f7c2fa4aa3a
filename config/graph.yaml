# Node sections of the graph (ROS 2 params-file; the model itself is config/thermal_mgmt.yaml).
# `thermal-mgmt run` merges: the model's `/**` section, these sections, the run's options.
# Every node also has: lockstep (bool, set by run), wait_for_start (bool, set by run),
# diagnostics_period_s (wall s, 1.0), use_sim_time (set by run for --rate > 1 and --lockstep).
# A parameter not set here has its node's default (docs/graph.md, "Node parameters"); the
# control layer's rules keep theirs in thermal_mgmt/control/: the fallback (mechanical), the
# lap player's lookahead_steps and its bound, the lock-step watchdogs' lockstep_timeout_s
# (the manager's shorter than the pump's, so the fallback answers before the pump's fail-safe).
# Set them here only to depart from those; the watchdogs (the manager's watchdog_periods, the
# pump's command_timeout_periods, the PIDs' input_timeout_periods) keep their nodes' defaults.
# The PID nodes' anti-windup is the model's `control.pid.anti_windup` (config/thermal_mgmt.yaml,
# the paper's `none`), as for `simulate`: the same command line gives the same lap offline and
# in the graph (a node section here does not set it: `run` refuses that). On a rig, where a long
# saturation (infeasible target, pump fail-safe, start-up) winds an integral without anti-windup
# up for minutes, choose `run --anti-windup conditional`
# (freezes the integral while it would push further into saturation; no tuning constant):
# docs/control.md, "Anti-windup".
anticyclical_controller:
  ros__parameters:
    control:
      target_coasting_k: 420.0    # anticyclical: a higher target while coasting
recorder:
  ros__parameters:
    discovery_period_s: 0.2       # wall s; sooner than its node's default: a new topic is recorded from its first messages
