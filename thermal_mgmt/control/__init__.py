"""The control layer's rules, pure (no ROS, no numba): what the graph and the nodes both obey.

- `strategies`: the strategy registry, one row per built-in controller (its name, whether it
  uses a PID and the feed-forward law, its compiled kernel's id, its candidate node). Every
  other module reads controller names and their properties from here.
- `schedule`: switch schedules (`--switch TIME:STRATEGY`, the manager's `switch_schedule`
  parameter) and which strategy is active at a step.
- `manager`: the controller manager's rules (candidates, forwarding, switch requests,
  watchdog); the controller_manager node wraps them.
- `lockstep`: the lock-step timing rules shared by the plan and the nodes (the plant's clock
  interval, the lap player's lookahead, the watchdogs' wall-clock silences).
- `flow_watch`: the plant's watch over the pump's answers (a pump host lost).

The control laws themselves (PID, feed-forward, the pump) are the model's
(`thermal_mgmt.model`); this package imports only `errors` and `topics`.
"""
