# Nominal-learning reward (eq. 2.15-2.20), per page size. Schema: tactrl.config.NominalRewardConfig.
# Calibrated by tools/calibrate_flip_reward.py --write (rule: tactrl/rewards/_nominal.py): per page, the warping
# demos' P_dc and electrode terms are -1 each on average, and the aggressive demos' binder drag (the largest any
# family makes) costs 0.25 of their sum. Gamma, Lambda in counts/Hz (eq. 2.17/2.19 as printed), D in mm.
# Measured (15 rollouts per family, seed 0) -> mean reward terms with these weights:
#   small semi_circular (G1+G2)^2 0.0109  (L1+L2)^2 0.0203  D   0.9 mm -> R_Pdc  -0.11  R_E  -0.10  R_markers  -0.01
#   small warping       (G1+G2)^2 0.0999  (L1+L2)^2 0.2003  D  14.8 mm -> R_Pdc  -1.00  R_E  -1.00  R_markers  -0.16
#   small aggressive    (G1+G2)^2 0.5519  (L1+L2)^2 0.1634  D  45.9 mm -> R_Pdc  -5.52  R_E  -0.82  R_markers  -0.50
#   large semi_circular (G1+G2)^2 0.0398  (L1+L2)^2 0.0213  D   3.3 mm -> R_Pdc  -0.12  R_E  -0.08  R_markers  -0.04
#   large warping       (G1+G2)^2 0.3442  (L1+L2)^2 0.2681  D   6.1 mm -> R_Pdc  -1.00  R_E  -1.00  R_markers  -0.07
#   large aggressive    (G1+G2)^2 0.6227  (L1+L2)^2 0.0982  D  44.2 mm -> R_Pdc  -1.81  R_E  -0.37  R_markers  -0.50
# §2.5.2 printed alpha 0.0075, sigma 0.0125 (large) / 0.05 (small), lambda 2.5: tuned to the real BioTac's
# counts, they make the simulated tactile terms ~1e-3 of the marker term (tactrl/rewards/_nominal.py).
defaults:
  - nominal_reward_schema
  - _self_

phi_hz: 100              # §2.4.3: BioTac P_dc and electrodes at 100 Hz
small:
  alpha: 10.006
  sigma: 4.99208
  lam: 0.0109001              # per mm of binder displacement
large:
  alpha: 2.90518
  sigma: 3.72931
  lam: 0.0113022              # per mm of binder displacement
