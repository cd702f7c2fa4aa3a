# The controller process dies on the straight: the manager's watchdog hands the pump to the
# mechanical fallback, which keeps the head at the mechanical pump's lap maximum.
name: controller_killed
description: >-
  The FF + PID controller's process is killed at 10 s (controller_kill, SIGKILL). The controller
  manager falls back to the mechanical pump in the same control period (lock-step: the ring
  waits for the watchdog, which acts after 0.5 s of wall time), and the head stays below 409 K.
lap: sprint_lap.csv
controller: ff_pid
target_k: 407.0
faults:
  - kind: controller_kill
    start_s: 10.0
expectations:
  - kind: fallback_within
    name: mechanical fallback within 3 periods
    fault: 0
    max_periods: 3
  - kind: max_temperature
    name: head below 409 K after the fallback
    start_s: 10.0
    max_k: 409.0
  - kind: no_message_lost
