# thermal_mgmt detailed plant: a 3D finite-volume conduction model of an inline cylinder head.
# ROS 2 params-file (`/**` section, as config/thermal_mgmt.yaml, which still supplies the lap,
# combustion maps, pump, inlet water temperature and the control laws). SI units, K.
# "chosen" = left open by the paper and set by us; "calibrated" = fitted inside its bound by
# `thermal-mgmt calibrate --plant detailed` (its report: config/detailed_calibration.json;
# docs/detailed_model.md, "Calibration"); "paper" = given.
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
        deck_htc_factor: 0.3                # calibrated: deck faces get factor x <alpha_c>(n, load); bound 0.3..1.0
        valve_htc_factor: 0.3               # chosen: valve and seat faces, same base (a valve is open a third of the cycle)
        liner_htc_factor: 1.0               # chosen: liner faces, same base, while exposed
        liner_exposure_fraction: 0.4        # chosen: share of the cycle the upper liner sees the gas
        exhaust_htc_factor: 0.8608          # calibrated: exhaust-port HTC = factor x <alpha_c>(n, load); bound 0.5..1.5
        exhaust_full_load_temperature_k: 1150.0  # chosen: port gas, turbocharged SI at full load
        exhaust_coasting_temperature_k: 470.0    # chosen: fuel cut, motored air (about the coasting ACT)
      water:
        # Per passage (each cylinder's head-jacket and block-jacket segment, its exhaust-bridge
        # passage): h = htc_correction x Nu(Re, Pr) k / D, Nu by Gnielinski (turbulent) blended
        # into Hausen's developing laminar flow below Re 4000 (thermal_mgmt/model/detailed/
        # water.py); A and D of the jackets from the grid's own sections; water (IAPWS-IF97) at
        # the film temperature. The branches (head, bridge passages, block) share the flow at
        # equal pressure drop (f L / D + K) rho v^2 / 2. Bounds of the calibrated values:
        # docs/detailed_model.md, "Calibration".
        temperature_model: outlet           # paper: eq. 4, T_w = T_wi + Q / (m c_p) on every wetted face (its 3D model uses it); segments = water warming along each jacket
        htc_correction: 1.3                 # calibrated: x the correlation on every water face; bound 0.7..1.3 (correlation scatter)
        deck_jet_htc_factor: 4.042          # calibrated: jets from the gasket's transfer holes on the jacket floor over the deck only; bound: h <= 70 kW/(m2 K) at 4.5 kg/s
        bridge_diameter_m: 0.003            # calibrated: drilled exhaust-bridge passage per cylinder; bound 3..6 mm (race heads)
        bridge_length_m: 0.06               # chosen: exhaust-side gallery to the spark-plug boss (half the head width)
        bridge_loss_coefficient: 1.5        # chosen: entry 0.5 + exit 1.0 of the drilling
        head_loss_coefficient: 9.999        # calibrated: the head jacket's bends and gasket transfer holes; bound 1..10
        block_loss_coefficient: 18.23       # calibrated: the block jacket and its transfer holes (sets the block's share); bound 1..20
        inlet_end: last                     # chosen: water enters at cylinder N, leaves at cylinder 1 (Indy 1 sees the warmest water)
      mass:
        # Heat capacity the grid does not carry (cam carrier, cam cover and bolted parts above
        # the roof; the block below the modelled upper liner), spread over the roof cells and
        # the liners' lowest layer of each cylinder.
        head_attached_kg_per_cylinder: 2.0  # calibrated: head total with it ~ 13-18 kJ/K for a real 2 l race head; bound 0..4 kg
        block_attached_kg_per_cylinder: 1.0 # chosen: cast-iron liner and block section below the modelled 40 mm; bound 0..4 kg
      positions:
        command: indy_1                     # paper: command variable "Indy 1" (cylinder 1 exhaust-valve bridge)
        depth_m: 0.001                      # paper: 1 mm below the surface
      solver:
        engine: full                        # full (CG every step; on this mesh cheaper per step than the ROM) or rom (reduced model, within 0.5 K of full: for refined meshes)
        cg_tolerance_k: 1.0e-5              # chosen: full model: CG stops when max |residual / diagonal| < this; lap statistics within 1e-4 K of 1e-6 K's (3.5 iterations a step, 4.5 at 1e-6); bound 0..1 K
        rom_tolerance: 1.0e-4               # chosen: basis singular values kept above this x the largest (the ROM's lap error against the full model <= 0.5 K: test/test_detailed_numerics.py -k reduced)
