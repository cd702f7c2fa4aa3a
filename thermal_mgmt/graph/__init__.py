"""The node graph as a product: plan, processes, the manager's rules, run (docs/graph_layer.md).

`launcher.run_graph(RunOptions(...))` runs the graph and returns the metrics from its bag:
`plan` (pure: nodes, parameters, process layout, checks), `monitor` (the launcher's node),
`container` (several nodes in one process), `supervisor` (children in one process group with
PR_SET_PDEATHSIG, so none survives the launcher). The controller names and the manager's rules
are the control layer's (`thermal_mgmt.control`), which the nodes read too.
"""
