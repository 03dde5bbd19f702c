# Page-flipping world (dissertation §2.4.3, §2.5.1) with two simulated BioTacs. Schema: tactrl.config.PageFlipEnvConfig.
# Measured choices (issue 3 prototype, tactrl/assets/page_flip/README.md): 0.5 ms implicitfast steps, elliptic
# cones, impratio 10, position-controlled fingers ~1.5 N each, strip hinges ~0.004 N m/rad.
defaults:
  - page_flip_schema
  - _self_

page: small                       # small (8.5 in flip width) | large (11 in); §2.5.1
world:
  n_strips: 10
  paper_gsm: 80.0                 # 80 g/m^2 paper: E ~ 4 GPa, t = 0.1 mm -> hinge k ~ 0.004 N m/rad
  paper_modulus_pa: 4.0e9
  paper_thickness_m: 1.0e-4
  hinge_damping_nms_per_rad: 2.0e-5
  binder_mass_kg: 0.5
  support_friction: 0.3
  pinch_depth_m: 0.005            # finger target 5 mm past contact: ~1.5 N at kp 300
  finger_kp_n_per_m: 300.0
  timestep_s: 0.0005
  control_hz: 100.0               # §2.4.3: BioTac channels at 100 Hz
  episode_steps: 600
biotac:
  pdc_counts_per_n: 120.0          # ~F / 2.3 cm^2 at 36.5 Pa per count
  electrode_kernel_mm: 3.0
  pdc_noise_counts: 1.0
  electrode_noise_counts: 2.0
