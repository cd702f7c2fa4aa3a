# thermal_mgmt detailed plant: a 3D finite-volume conduction model of an inline cylinder head.
# ROS 2 params-file (`/**` section, as config/thermal_mgmt.yaml, which still supplies the lap,
# combustion maps, pump, inlet water temperature and the control laws). SI units, K.
# "chosen" = left open by the paper and set by us; "calibrated" = chosen so the default config
# gives the paper's detailed results (docs/detailed_model.md, "Calibration"); "paper" = given.
/**:
  ros__parameters:
    detailed:
      geometry:
        cylinders: 4                        # paper: inline four (turbocharged SI race engine)
        bore_m: 0.086                       # chosen: 2.0 l-class race engine
        cylinder_pitch_m: 0.100             # chosen: bore + 14 mm siamese web with water between liners
        head_width_m: 0.130                 # chosen: intake face to exhaust face (y)
        deck_thickness_m: 0.004             # chosen: gas face to the water-jacket floor
        jacket_height_m: 0.026              # chosen: head water-jacket height above the deck
        roof_thickness_m: 0.006             # chosen: head top plate above the jacket
        wall_thickness_m: 0.005             # chosen: outer walls, port walls (in-plane; one cell at least)
        intake_valve_diameter_m: 0.028      # chosen: 4 valves on a flat deck (0.33 x bore)
        exhaust_valve_diameter_m: 0.025     # chosen: 0.29 x bore
        valve_offset_x_m: 0.018             # chosen: valve centres at x_c +/- this (5 mm exhaust bridge)
        valve_offset_y_m: 0.016             # chosen: intake at -y, exhaust at +y
        valve_thickness_m: 0.003            # chosen: valve head disc
        seat_width_m: 0.003                 # chosen: valve seat ring (steel) around each valve
        port_floor_m: 0.012                 # chosen: port channel floor above the gas face
        port_roof_m: 0.024                  # chosen: port channel roof (the roof positions 1 mm above)
        port_throat_ratio: 0.70             # chosen: port shaft radius / valve radius above each valve
        liner_length_m: 0.040               # chosen: upper liner modelled (below, the block is adiabatic)
        liner_thickness_m: 0.005            # chosen: wet liner wall
        liner_jacket_width_m: 0.006         # chosen: block water around the liner
      mesh:
        max_cell_m: 0.006                   # chosen: in-plane cell (x, y) and the coarsest z cell (12,670 solid cells)
        surface_cell_m: 0.002               # chosen: cells at the gas faces (their centre 1 mm deep)
        refine: 1                           # mesh refinement factor per direction (--mesh-refine)
      materials:                            # chosen: handbook values near 400-500 K
        head:   {conductivity_w_m_k: 150.0, density_kg_m3: 2700.0, heat_capacity_j_kg_k: 900.0}  # cast AlSi7Mg (paper: aluminium head)
        valve:  {conductivity_w_m_k: 21.0, density_kg_m3: 7900.0, heat_capacity_j_kg_k: 480.0}   # valve steel
        seat:   {conductivity_w_m_k: 35.0, density_kg_m3: 7800.0, heat_capacity_j_kg_k: 480.0}   # sintered steel seat ring
        liner:  {conductivity_w_m_k: 50.0, density_kg_m3: 7200.0, heat_capacity_j_kg_k: 500.0}   # grey cast iron
      gas:
        # Combustion side from the lumped maps <alpha_c>(n, load), T_mod(n, load) (config/thermal_mgmt.yaml),
        # referred to the gas-side face here (the lumped chi and its HTC scale belong to the lumped model).
        deck_htc_factor: 0.45               # calibrated: deck faces get factor x <alpha_c>(n, load); above ~0.67 the 407 K mechanical reference is out of reach (~0.55 before the wetted jacket floor)
        valve_htc_factor: 0.3               # chosen: valve and seat faces, same base (a valve is open a third of the cycle)
        liner_htc_factor: 1.0               # chosen: liner faces, same base, while exposed
        liner_exposure_fraction: 0.4        # chosen: share of the cycle the upper liner sees the gas
        exhaust_htc_factor: 0.8             # chosen: exhaust-port HTC = factor x <alpha_c>(n, load)
        exhaust_full_load_temperature_k: 1150.0  # chosen: port gas, turbocharged SI at full load
        exhaust_coasting_temperature_k: 470.0    # chosen: fuel cut, motored air (about the coasting ACT)
      water:
        # alpha_w = alpha_ref,jacket (m_jacket / m_ref,jacket)^m with m_jacket = fraction x m and
        # m_ref,jacket = fraction x engine.reference_flow_kg_s; m = engine.reynolds_exponent.
        head_reference_htc_w_m2_k: 12000.0  # chosen: head jacket at the reference flow (paper: ~1e4)
        block_reference_htc_w_m2_k: 8000.0  # chosen: block jacket around the liners
        deck_floor_htc_factor: 4.0          # calibrated: jacket floor over the deck (jets from the gasket transfer holes); below ~2.1 the 407 K reference is out of reach (~3 before the wetted jacket floor)
        block_flow_fraction: 0.2            # chosen: share of the flow through the block jacket
        inlet_end: last                     # chosen: water enters at cylinder N, leaves at cylinder 1 (Indy 1 sees the warmest water)
      positions:
        command: indy_1                     # paper: command variable "Indy 1" (cylinder 1 exhaust-valve bridge)
        depth_m: 0.001                      # paper: 1 mm below the surface
      solver:
        engine: rom                         # rom (reduced model, default) or full (CG every step)
        cg_tolerance_k: 1.0e-6              # full model: CG stops when max |residual / diagonal| < this
        rom_tolerance: 3.0e-4               # chosen: basis singular values kept above this x the largest; rank 194, lap error 0.32 K (mechanical pump), 0.25 K (PID flows, 420 K) against the full model (4e-4: rank 178, 0.45 K; 5e-4: rank 170, 0.55 K)
