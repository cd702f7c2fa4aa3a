# The pump loses half of its flow on the straight (a worn impeller, an air lock).
name: pump_half_flow
description: >-
  From 6 s to 16 s the pump delivers at most 0.9 kg/s instead of 4.5 kg/s (pump_max_flow), about
  half of the 1.5 kg/s FF + PID at 407 K asks for at full load there. The head runs hotter than
  its target, to about 417 K, but stays below the 420 K engine limit and spends less than 3 s
  above 415 K; the water stays well below boiling.
lap: sprint_lap.csv
controller: ff_pid
target_k: 407.0
faults:
  - kind: pump_max_flow
    max_flow_kg_s: 0.9
    start_s: 6.0
    end_s: 16.0
expectations:
  - kind: max_temperature
    name: head below the 420 K engine limit
    max_k: 420.0
  - kind: time_above
    name: less than 3 s above 415 K
    temperature_k: 415.0
    max_s: 3.0
  - kind: boiling_margin
    name: the water stays 10 K below boiling
    min_k: 10.0
