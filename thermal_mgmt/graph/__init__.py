"""The node graph as a product: launcher (plan, start, wait, stop), process supervision.

`launcher.run_graph(RunOptions(...))` runs the graph (one process per node or one process) and
returns the metrics from its bag; `supervisor.Supervisor` keeps the children in one process group
with PR_SET_PDEATHSIG, so none survives the launcher.
"""
