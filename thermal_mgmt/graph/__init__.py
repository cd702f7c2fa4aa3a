"""The node graph as a product: plan, processes, the manager's rules, run (docs/graph_layer.md).

`launcher.run_graph(RunOptions(...))` runs the graph and returns the metrics from its bag:
`plan` (pure: nodes, parameters, process layout, checks), `candidates` (the built-in controller
names), `manager_rules` (pure: switching, freshness, watchdog), `monitor` (the launcher's node),
`container` (several nodes in one process), `supervisor` (children in one process group with
PR_SET_PDEATHSIG, so none survives the launcher).
"""
