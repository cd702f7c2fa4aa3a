"""The paper's offline studies, each in a module of its own.

- `sweep`: a strategy at every target, the feasible and std-limited ranges (`thermal-mgmt sweep`);
- `montecarlo`: PID gain sets sampled in a box, scored and ranked (`thermal-mgmt montecarlo`);
- `anticyclical`: anticyclical targets against the constant target of the same lap mean
  (`thermal-mgmt study anticyclical`);
- `two_stage`: the paper's two stages side by side, the best Monte Carlo sets and the paper's
  strategies on the lumped plant and a second one (`thermal-mgmt twostage`);
- `paper_figures`: the runs and figures of the paper's detailed-model findings, on the lumped and
  the detailed plant (test/test_detailed_paper.py, tools/detailed_findings.py,
  `bench/bench_detailed.py --paper`);
- `numbers`: the numbers in the studies' option values (START:STOP:STEP, A:B, FULL:COASTING).

The first four run on any plant. Pure logic (no argparse, no plotting): `thermal_mgmt.cli.studies`
and `thermal_mgmt.cli.twostage` parse and write, `thermal_mgmt.plots.studies` and
`thermal_mgmt.plots.twostage` draw.
"""
