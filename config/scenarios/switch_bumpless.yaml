# A scheduled switch from the mechanical pump to FF + PID with the live swap's handover.
name: switch_bumpless
description: >-
  The run starts on the mechanical pump and switches to FF + PID at 10 s (the handover of a live
  swap: the PID takes over from the last command). The command steps by less than 0.05 kg/s at
  the switch, and the head is regulated to within 1 K of its target afterwards.
lap: sprint_lap.csv
controller: mechanical
target_k: 407.0
switches:
  - time_s: 10.0
    to: ff_pid
expectations:
  - kind: switch_flow_step
    name: no bump at the switch
    max_kg_s: 0.05
  - kind: max_temperature
    name: within 1 K of the target after the switch
    start_s: 12.0
    max_k: 408.0
