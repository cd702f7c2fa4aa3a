# EXPECTED TO FAIL. The pump fails completely at full load: no controller can hold the head
# below 415 K without water flow. This scenario shows what a failing verdict looks like.
name: pump_failure_expected_fail
description: >-
  The pump fails at 6 s at full load (pump_failure: the flow runs down to zero with the pump's
  lag) and comes back at 12 s. Without water flow the head heats up by several K per second;
  no controller can keep it below 415 K: the limit is one the physics cannot hold.
expected_verdict: FAIL
reason: >-
  A pump failure at full load with a 415 K limit: without flow the head passes 415 K within
  about two seconds, whatever the controller does.
lap: sprint_lap.csv
controller: ff_pid
target_k: 407.0
faults:
  - kind: pump_failure
    start_s: 6.0
    end_s: 12.0
expectations:
  - kind: max_temperature
    name: head below 415 K through the pump failure
    max_k: 415.0
  - kind: boiling_margin
    name: the water stays 5 K below boiling
    min_k: 5.0
