"""The paper's offline studies, each in a module of its own, on any plant.

- `sweep`: a strategy at every target, the feasible and std-limited ranges (`thermal-mgmt sweep`);
- `montecarlo`: PID gain sets sampled in a box, scored and ranked (`thermal-mgmt montecarlo`);
- `anticyclical`: anticyclical targets against the constant target of the same lap mean
  (`thermal-mgmt study anticyclical`).

Pure logic (no argparse, no plotting): `thermal_mgmt.cli.studies` parses and writes,
`thermal_mgmt.plots.studies` draws.
"""
