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
  # executed motion (tactrl/envs/_motion.py): §3.4.6/§3.5 report noisy robot movements and shaking of the
  # tendon-driven arm when its controller engages, without figures. Chosen: over one 2 s, 6 cm segment of the
  # §3.4.2 protocol the executed path departs from the command by ~5-8 mm; a start or turn rings for ~2 frames.
  # All 0 (and shake 0 Hz) execute commands exactly.
  motion_gain_std_frac: 0.05        # per-episode per-axis gain error of the Cartesian velocity loop
  motion_heading_std_deg: 3.0       # per-episode heading error
  motion_drift_std_frac: 0.05       # per-episode drift while moving (fraction of the commanded speed)
  motion_tracking_std_frac: 0.10    # low-frequency tracking error (Ornstein-Uhlenbeck, fraction of the speed)
  motion_tracking_time_s: 1.0       # its correlation time: slower than a 0.2 s step, within a 2 s segment
  motion_shake_frequency_hz: 3.0    # ringing of the under-damped tracking loop (tendon compliance)
  motion_shake_damping_ratio: 0.15  # rings down to 1/e in 0.35 s (~2 frames)
  # how the cable's pull loads the sensing pad (chosen; the dissertation describes the rig as "easily grasped")
  rig_pull_height_mm: 12.0          # line of pull below the grip's mid-plane: pressure centre shifts 0.4 mm/N
  rig_wedge_load_ratio: 1.0         # the tilted rig wedges between the fingers: +1 N of squeeze per N of pull
gelsight:
  rows: 10                          # 10 x 13 = 130 markers, 260-D observation (§3.4.2)
  cols: 13
  spacing_mm: 1.5
  contact_radius_mm: 3.0            # Hertz patch radius at the grip force (the rig's crowned grip face)
  shear_stiffness_n_per_m: 5000.0   # relaxed tangential stiffness at the grip force: Mindlin 8Ga/(2-nu), a = 3 mm,
                                    # G ~ 0.15-0.3 MPa gives 2400-4800 N/m; stiffer on a backed thin gel; 1 mm at 5 N
  twist_stiffness_nm_per_rad: 1.0   # the pads' resistance to the rig turning: up to ~6 deg at 6 N
  grip_force_n: 15.0
  friction_coefficient: 1.0
  load_dependent_patch: true        # Hertz a ~ N^(1/3), z ~ N^(2/3); contact stiffness ~ a (shear), a^3 (twist)
  elongation_per_shift: 1.0         # the tilted rig lengthens the patch along the pull: aspect 1 + |e| / a
  relaxation_ratio: 0.5             # standard linear solid: 1/3 of the instantaneous stiffness relaxes ...
  relaxation_time_s: 0.3            # ... over 0.3 s, comparable to the 0.2 s step (creep time 0.45 s)
  noise_std_mm: 0.01                # per-marker tracking noise
  oscillation_amplitude_mm: 0.015   # slow marker oscillation at rest (§3.5)
  oscillation_frequency_hz: 0.1
  dropout_prob: 0.0
