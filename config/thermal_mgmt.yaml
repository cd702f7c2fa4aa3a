# thermal_mgmt model parameters: a ROS 2 params-file.
# `/**` (every node) holds the model; the nodes and the offline tools read the same values, so
# `--ros-args --params-file config/thermal_mgmt.yaml` configures the graph exactly as `simulate`.
# SI units, temperatures in K. "paper" = given by Hoelz et al.; "chosen" = left open by the paper
# and set by us; "fitted" = left open and fitted (with the combustion maps' single HTC scale) so
# the lumped model reproduces the paper's lumped-model headlines (docs/model.md, "Calibration").
/**:
  ros__parameters:
    engine:
      solid_heat_capacity_j_kg_k: 900.0     # paper: aluminium cylinder head
      solid_density_kg_m3: 2700.0           # paper says 2.7 kg/m^3: a slip, aluminium is 2700
      wall_thickness_m: 0.015               # paper: characteristic wall thickness dx = 15 mm
      area_ratio_chi: 0.3                   # paper: combustion-side / water-side effective area
      reference_htc_w_m2_k: 16120.0         # fitted, within the paper's "~1e4" at m_ref
      reference_flow_kg_s: 1.2              # chosen: representative mean flow (paper), near the mechanical pump's lap mean 1.3 kg/s
      reynolds_exponent: 0.7                # paper: turbulent Reynolds exponent m
      water_wetted_area_m2: 0.2021          # fitted: sets heat flow in W and the water heating
      inlet_water_temperature_k: 374.9       # fitted: pressurised race coolant; paper's T_w0 = 373 K
      water_heat_capacity_j_kg_k: 4180.0    # chosen: water (the paper says water, no value)
      initial_temperature_k: 400.0          # chosen: the head at the start of a run (docs/control.md, "The start")
      coolant_pressure_pa: 350000.0         # chosen: absolute coolant system pressure (race cap ~2.5 bar gauge); saturation 412.0 K (IAPWS-IF97); the models have no boiling, metrics report the margin
    combustion:
      # Cycle-averaged <alpha_c> and ACT T_mod = <alpha_c T_gas>/<alpha_c> (paper eq. 2 and text),
      # conditioned on speed and load state (part load neglected, as in the paper). Derived by
      # `python tools/woschni_maps.py` (thermal_mgmt/model/woschni.py): a single-zone cycle of a
      # 2.5 bar turbocharged SI engine with Woschni's correlation and cycle-to-cycle variation
      # (200 cycles, seed 1967); coasting is the same engine motored, throttled, fuel cut. The
      # HTC columns are the raw Woschni means x 1.373 (one factor for both load states: the lumped
      # coefficient is referred to the water-wetted area and a representative head location);
      # the ACT columns are as derived. See docs/model.md, "Calibration" and "Woschni maps".
      speed_rpm: [4000.0, 5000.0, 6000.0, 7000.0, 8000.0, 9000.0, 10000.0]
      full_load_htc_w_m2_k: [875.6, 1015.6, 1152.9, 1285.0, 1415.5, 1538.2, 1660.5]
      full_load_act_k: [1271.7, 1248.4, 1235.5, 1226.1, 1219.8, 1208.6, 1203.5]
      coasting_htc_w_m2_k: [225.5, 269.5, 311.8, 352.7, 392.8, 431.0, 468.9]
      coasting_act_k: [460.7, 461.0, 461.2, 461.4, 461.4, 461.8, 461.9]
    pump:
      time_constant_s: 0.2                  # paper: PT1, tau_p = 0.2 s (corner 5 rad/s = 0.8 Hz)
      min_flow_kg_s: 0.25                   # paper
      max_flow_kg_s: 4.5                    # paper
    hydraulics:
      # chosen (paper gives no pump model): circuit pressure drop ~ flow^2, 1.5 bar at 3 kg/s,
      # hydraulic power P = dp * flow / rho (about 1.5 kW at 4.5 kg/s).
      reference_pressure_drop_pa: 150000.0
      reference_flow_kg_s: 3.0
      water_density_kg_m3: 960.0            # water near 370 K
    control:
      period_s: 0.01                        # chosen: 100 Hz control loop
      target_k: 407.0                       # paper: Monte Carlo target
      target_coasting_k: 407.0              # equal = fixed target; higher = anticyclical
      reference_max_temperature_k: 407.0    # paper: mechanical pump ratio set to this lap maximum
      pid:
        kp_kg_k_s: -1.4                     # paper
        ki_kg_k_s2: -0.05                   # paper
        kd_kg_k: -1.0                       # paper
        derivative_filter_s: 0.05           # chosen: 5 periods; D on the measurement
        anti_windup: none                   # paper's runs; simulate and run alike (--anti-windup)
        tracking_time_s: 0.3                # chosen: back-calculation time constant; the tracking acts on FF + I + D (not P), and T_t <= 0.3 s keeps the mean error inside the limits within 0.3 K on three laps (docs/control.md)
    simulation:
      laps: 3                               # chosen: 2 warm-up laps, metrics from the last
      max_laps: 12                          # chosen: a run whose last two laps differ by more than 0.01 K is re-run with twice the laps, up to this (docs/control.md)

