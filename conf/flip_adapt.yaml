# recipes/flip_adapt.py (dissertation §2.5.3-2.5.4): a large-page nominal (a flip_nominal run) adapted to small
# pages by perceptual coupling (eq. 2.21) under the trace-matching reward (eq. 2.22), from touch alone.
#   python recipes/flip_adapt.py nominal=<flip_nominal large run>                               # PCA, goal known
#   python recipes/flip_adapt.py nominal=<run> adapt.representation=apical                      # §2.5.3, 36-D
#   python recipes/flip_adapt.py nominal=<run> adapt.goal=learned                               # §2.5.4, 28-D
#   python recipes/flip_adapt.py -m nominal=<run> seed=0,1,2 adapt.representation=apical,pca    # three trials each
#   python recipes/flip_adapt.py nominal=<run> reference=<flip_nominal small run>               # + the "ideal" of figs. 2.13-2.14
defaults:
  - flip_adapt_schema
  - env: page_flip
  - search: more
  - recorder: "off"               # recorder=mcap records every rollout
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
nominal: ???                      # a flip_nominal run folder (its skill.json)
reference: null                   # optional: a flip_nominal run on the novel page, the ideal to compare with
recorder:
  file: flip_adapt.mcap           # recordings/flip_adapt_<page>.mcap
  multirate:
    tactile/pac: {axis: -1, rate_hz: 2200.0}
adapt:
  representation: pca             # apical (4-D) | pca (3-D); §2.5.4 uses pca
  goal: known                     # known (§2.5.3) | learned (§2.5.4: + the goal y-coordinate)
  page: small                     # §2.5.3-2.5.4: adapt the large-page nominal to small pages
  coupling:
    n_kernels: 3                  # §2.5.3: three Gaussian basis functions per channel
    width_scale: 1.0
  coupling_exploration_rad: 0.03  # a 1-sd weight x a 1-sd channel deviation -> ~this joint offset (rad)
  goal_std_m: 0.03                # initial sd of the goal y: the world's small/large goals lie ~60 mm apart
  study: true                     # fig. 2.9: six trajectories x study_rollouts under both representations
  study_rollouts: 15              # §2.5.3: 15 rollouts of each
learning:
  rollouts: null                  # null: 9 (goal known, fig. 2.11) / 16 (goal learned, §2.5.4) updates = 80 / 115 rollouts
  batch: 10                       # figs. 2.10, 2.12: mean and variance per batch of 10 rollouts
  eval_rollouts: 10               # figs. 2.11, 2.13-2.14: 10 rollouts before and after
  workers: 1
  progress: true
