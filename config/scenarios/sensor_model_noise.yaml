# The controller sees a real thermocouple: 0.1 s lag, 0.2 K noise, 0.1 K resolution.
name: sensor_model_noise
description: >-
  The head sensor is a thermocouple with a 0.1 s time constant, 0.2 K of noise (seed 7) and a
  0.1 K resolution, and drifts by -0.2 K/s for 5 s (sensor_drift, reading low: the controller
  under-cools). FF + PID at 407 K (the paper's PID, no anti-windup, as the graph runs it by
  default) keeps the head below 409.5 K, its std over the last 15 s within 3.5 K.
lap: sprint_lap.csv
controller: ff_pid
target_k: 407.0
sensor:
  time_constant_s: 0.1
  noise_sigma_k: 0.2
  quantisation_k: 0.1
  seed: 7
faults:
  - kind: sensor_drift
    rate_k_s: -0.2
    start_s: 20.0
    end_s: 25.0
expectations:
  - kind: max_temperature
    name: head below 409.5 K
    max_k: 409.5
  - kind: std_temperature
    name: std over the last 15 s within 3.5 K
    start_s: 15.0
    max_k: 3.5
