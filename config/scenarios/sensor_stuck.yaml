# The head thermocouple freezes on the straight for 6 s: FF + PID regulates a reading that no
# longer moves, the feed-forward part still follows the load. The head must stay within 8 K of
# the 407 K target and return to it after the sensor recovers.
name: sensor_stuck
description: >-
  The head temperature reading freezes for 6 s at full load (sensor_stuck); FF + PID at 407 K
  keeps the head below 415 K on its feed-forward part and settles again afterwards.
lap: sprint_lap.csv
controller: ff_pid
target_k: 407.0
faults:
  - kind: sensor_stuck
    start_s: 8.0
    end_s: 14.0
expectations:
  - kind: max_temperature
    name: head stays below 415 K
    max_k: 415.0
  - kind: std_temperature
    name: steady again after the fault
    start_s: 20.0
    max_k: 3.5
  - kind: no_message_lost
