"""The ROS 2 nodes of the graph: thin adapters around `thermal_mgmt.model`.

One module per node, each with a node class (usable in-process) and `main()` (console script);
`bag_player` is the player of `thermal-mgmt play` on a node the command makes. Shared helpers
(model parameters, QoS, lock-step inputs, diagnostics, main loop) in `common`.
"""
