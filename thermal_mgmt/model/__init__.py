"""The pure model: physics, pump, control laws, laps, metrics. No ROS import anywhere in here.

Nodes and offline tools both call these modules; `kernel` compiles the same functions with numba
for the offline loops.
"""
