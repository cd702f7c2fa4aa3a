"""The ROS 2 nodes of the graph: thin adapters around `thermal_mgmt.model`.

One module per node, each with a node class (usable in-process) and `main()` (console script).
Shared helpers (model parameters, QoS, lock-step inputs, diagnostics, main loop) in `common`.
"""
