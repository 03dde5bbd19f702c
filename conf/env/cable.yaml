# Elastic-cable world (dissertation §3.4.1) with a simulated GelSight (§3.4.2). Schema: tactrl.config.CableEnvConfig.
defaults:
  - cable_schema
  - _self_

world:
  cable_stiffness_n_per_m: 40.0     # calibrated tendon: tension = k (L - L0), slack for L <= L0 (assets/cable/README.md)
  cable_rest_length_m: 0.55         # L0 of the tether->rod->rig path
  control_hz: 5.0                   # §3.4.2: actions and touch at 5 Hz
  episode_steps: 450                # §3.4.2: 90 s rollouts
  max_speed_m_per_s: 0.05
  d_min_m: 0.20                     # workspace in (d, alpha): the cable stays taut inside it
  d_max_m: 0.32
  alpha_min_deg: -60.0
  alpha_max_deg: 60.0
  start_length_m: 0.20              # §3.4.2: start with the cable minimally stretched
  baseline_length_m: 0.15           # §3.4.2: baseline frame with the cable not quite taut
gelsight:
  rows: 10                          # 10 x 13 = 130 markers, 260-D observation (§3.4.2)
  cols: 13
  spacing_mm: 1.5
  shear_stiffness_n_per_m: 8000.0   # gel tangential stiffness: ~0.6 mm marker shear at 5 N
  twist_stiffness_nm_per_rad: 2.0
  grip_force_n: 15.0
  friction_coefficient: 1.0
  noise_std_mm: 0.01                # per-marker tracking noise
  oscillation_amplitude_mm: 0.015   # slow marker oscillation at rest (§3.5)
  oscillation_frequency_hz: 0.1
  dropout_prob: 0.0
