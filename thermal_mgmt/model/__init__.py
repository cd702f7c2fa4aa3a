"""The pure model: physics, pump, control laws, switching, laps, metrics. No ROS import here.

Nodes and offline tools both call these modules; `kernel` compiles the same functions with numba
for the offline loops.
"""
