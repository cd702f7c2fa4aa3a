# A controller bug: NaN commands for 2 s. The pump rejects them and holds its last valid command.
name: controller_nan
description: >-
  The PID sends NaN for 2 s at full load (controller_nan). The pump actuator rejects every one
  and holds the last valid command; the head stays below 410 K.
lap: sprint_lap.csv
controller: pid
target_k: 407.0
faults:
  - kind: controller_nan
    start_s: 4.0
    end_s: 6.0
expectations:
  - kind: max_temperature
    name: head below 410 K
    max_k: 410.0
  - kind: no_message_lost
