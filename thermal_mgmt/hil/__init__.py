"""HIL test sequences, pure (no ROS import): scenario files, fault injectors, verdicts, reports.

- `schema`: the scenario file (YAML) -> a validated `Scenario` (one UserError line otherwise);
- `faults`: the fault injectors the graph's nodes host (sensor, pump, controller, topic);
- `expectations`: the evaluators of a scenario's expectations over a recorded run;
- `verdicts`: verdicts of expectations and scenarios, the summary;
- `junit`, `report`: the JUnit XML and the self-contained HTML report.

`thermal-mgmt test` (thermal_mgmt/cli/hil.py) runs the scenarios as graph runs.
"""
