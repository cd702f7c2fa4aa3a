"""The detailed plant: a 3D finite-volume conduction model of an inline cylinder head.

geometry.py builds the labelled voxel grid from documented parameters, params.py validates them,
assemble.py makes the conductance and boundary matrices, solver.py steps the full model
(backward Euler, preconditioned CG), rom.py the reduced model, plant.py wraps both as a
`model.plant.Plant`, loop.py runs strategies on any plant offline.
"""
