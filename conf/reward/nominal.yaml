# Nominal-learning reward (eq. 2.15-2.20), per page size. Schema: tactrl.config.NominalRewardConfig.
# Calibrated by tools/calibrate_flip_reward.py --write (rule: tactrl/rewards/_nominal.py): per page, the warping
# demos' P_dc and electrode terms are -1 each on average, and the aggressive demos' binder drag (the largest any
# family makes) costs 0.25 of their sum. Gamma, Lambda in counts/Hz (eq. 2.17/2.19 as printed), D in mm.
# Measured (15 rollouts per family, seed 0) -> mean reward terms with these weights:
#   small semi_circular (G1+G2)^2 0.0234  (L1+L2)^2 0.0285  D  17.5 mm -> R_Pdc  -0.03  R_E  -0.01  R_markers  -0.03
#   small warping       (G1+G2)^2 0.7284  (L1+L2)^2 1.9452  D  94.1 mm -> R_Pdc  -1.00  R_E  -1.00  R_markers  -0.18
#   small aggressive    (G1+G2)^2 13.3872  (L1+L2)^2 1.9974  D 267.8 mm -> R_Pdc -18.38  R_E  -1.03  R_markers  -0.50
#   large semi_circular (G1+G2)^2 0.0242  (L1+L2)^2 0.0188  D  18.4 mm -> R_Pdc  -0.04  R_E  -0.01  R_markers  -0.04
#   large warping       (G1+G2)^2 0.6174  (L1+L2)^2 1.7690  D  66.2 mm -> R_Pdc  -1.00  R_E  -1.00  R_markers  -0.13
#   large aggressive    (G1+G2)^2 18.7658  (L1+L2)^2 3.3319  D 263.3 mm -> R_Pdc -30.39  R_E  -1.88  R_markers  -0.50
# §2.5.2 printed alpha 0.0075, sigma 0.0125 (large) / 0.05 (small), lambda 2.5: tuned to the real BioTac's
# counts, they make the simulated tactile terms ~1e-3 of the marker term (tactrl/rewards/_nominal.py).
defaults:
  - nominal_reward_schema
  - _self_

phi_hz: 100              # §2.4.3: BioTac P_dc and electrodes at 100 Hz
small:
  alpha: 1.3729
  sigma: 0.514084
  lam: 0.00186738              # per mm of binder displacement
large:
  alpha: 1.61957
  sigma: 0.565277
  lam: 0.00189886              # per mm of binder displacement
