# recipes/flip_nominal.py (dissertation §2.5.2): from a warping demonstration's DMP, policy search under the
# tactile + binder reward (eq. 2.15-2.20) learns a nominal flip for one page size.
#   python recipes/flip_nominal.py                                   # large page, MORE, 41 updates (240 rollouts)
#   python recipes/flip_nominal.py -m page=small,large               # both page sizes
#   python recipes/flip_nominal.py -m seed=0,1,2                     # three independent trials (§2.5.2)
#   python recipes/flip_nominal.py search=cmaes                      # the CMA-ES baseline, same rollout budget
#   python recipes/flip_nominal.py resume=true hydra.run.dir=<run>   # continue a stopped run
defaults:
  - flip_nominal_schema
  - env: page_flip
  - search: more
  - reward: nominal
  - recorder: "off"               # recorder=mcap records every rollout (~25k messages each: ~1 GB for a trial)
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
page: large                       # §2.5.2: one page size per run; -m page=small,large for both
sensor_seed: 0                    # the BioTac units: the same pair of sensors in every run of a study
recorder:
  file: flip_nominal.mcap         # recordings/flip_nominal_<page>.mcap
  multirate:                      # BioTac P_ac: 22 samples per 10 ms step, each its own 2200 Hz message
    tactile/pac: {axis: -1, rate_hz: 2200.0}
demo:
  family: warping                 # §2.4.4: learning starts from a warping demonstration
  seed: 0                         # one demonstration per page size, the same for every trial
dmp:
  n_kernels: 10                   # §2.5.2: ten parameters per joint -> 30 for J2, J4, J6
  alpha_y: 25.0
  beta_y: 6.25                    # alpha_y / 4: critically damped
  alpha_v: 20.0
  substeps: 10                    # 1 ms integration sub-steps per 10 ms control step
learning:
  # The rollout budget; null: §2.5.2's 25 (small) / 41 (large) policy updates on its schedule (a pool of 40, then an
  # update every 5; search.initial_pool / samples_per_update) = 160 / 240 rollouts. search=cmaes gets the same.
  rollouts: null
  batch: 10                       # fig. 2.5: mean and variance per batch of 10 rollouts
  eval_rollouts: 15               # table 2.1, figs. 2.7-2.8: 15 rollouts of the first and the last policy
  # §2.5.2: a diagonal covariance "tuned based on preliminary data": each weight's sd moves its joint's
  # trajectory by at most this angle (rad; tactrl/learning/_common.py:exploration_cov).
  exploration_rad: [0.01, 0.01, 0.01]
  workers: 1                      # >1: open-loop rollouts in worker processes (tactrl.envs.PageFlipRolloutPool)
  progress: true
