# recipes/collect.py: fill a replay buffer with tactile cable interactions (§3.4.2).
#   python recipes/collect.py env=cable seed=3 collect.rollouts=4
#   python recipes/collect.py collect.rollouts=260          # the paper's scale
#   python recipes/collect.py -m seed=0,1                   # local parallel sweep (joblib)
#   python recipes/collect.py -m seed=0,1 hydra/launcher=submitit_slurm   # on a Slurm cluster
defaults:
  - collect_schema
  - env: cable
  - policy: random_sectors
  - recorder: mcap
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
collect:
  rollouts: 4
  slice_len: 50
