# Page-flipping world (dissertation §2.4.3, §2.5.1) with two simulated BioTacs. Schema: tactrl.config.PageFlipEnvConfig.
# What is flipped is a stack of 20 sheets (§2.5.2, "grips a pre-set stack of 20 pages"): mass and hinge stiffness
# follow from sheets x one sheet's grammage, modulus and thickness (tactrl/assets/page_flip/README.md). Measured
# choices: 0.625 ms implicitfast steps (16 per 10 ms step), elliptic cones, impratio 10, fingers ~5 N each, a 1.5 kg binder whose rings
# damp the stack's turning.
defaults:
  - page_flip_schema
  - _self_

page: small                       # small (8.5 in flip width) | large (11 in); §2.5.1
world:
  sheets: 20                      # §2.5.2: a pre-set stack of 20 pages (1: a single sheet)
  n_strips: 10
  paper_gsm: 80.0                 # one sheet: 80 g/m^2 paper, E ~ 4 GPa, t = 0.1 mm
  paper_modulus_pa: 4.0e9
  paper_thickness_m: 1.0e-4
  sheet_hinge_damping_nms_per_rad: 2.0e-5
  spine_damping_nms_per_rad: 5.0e-3  # the stack turning on the binder rings
  binder_mass_kg: 1.5             # binder + the rest of the notebook
  support_friction: 0.3
  pinch_depth_m: 0.005            # finger target 5 mm past contact: ~5 N at kp 1000
  finger_kp_n_per_m: 1000.0
  timestep_s: 0.000625            # 16 substeps per 10 ms step (measured: README)
  control_hz: 100.0               # §2.4.3: BioTac channels at 100 Hz
  episode_steps: 600
biotac:
  pdc_counts_per_n: 120.0          # ~F / 2.3 cm^2 at 36.5 Pa per count
  electrode_kernel_mm: 3.0
  pdc_noise_counts: 1.0
  electrode_noise_counts: 2.0
