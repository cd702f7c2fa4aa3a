"""The detailed plant: a 3D finite-volume conduction model of an inline cylinder head.

geometry.py builds the labelled voxel grid from documented parameters, params.py validates them,
assemble.py makes the conductance and boundary matrices, solver.py steps the full model
(Crank-Nicolson, preconditioned CG), rom.py the reduced model (its basis rom_basis.py, its
compiled step rom_kernels.py, its disk cache rom_cache.py), plant.py wraps both as a
`model.plant.Plant`, study.py runs lap studies on it (the offline closed loop on any plant is
`model.plant_loop`). The paper's detailed-model figures on this plant are a study:
`thermal_mgmt.studies.paper_figures`.
"""
