# The head thermocouple freezes on the straight for 6 s, at a reading just above the target.
name: sensor_stuck
description: >-
  The head temperature reading freezes for 6 s at full load (sensor_stuck), at about 407.5 K,
  just above the 407 K target: the PID of FF + PID keeps adding flow and the head cools far
  below its target (to about 392 K) but never overheats (below 415 K); once the sensor is back
  the loop settles again (std over the last 10 s within 3.5 K).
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
