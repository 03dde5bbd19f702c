# recipes/flip_demos.py: the three demonstration families of §2.4.3 on both page sizes (fig. 2.3 in sim).
#   python recipes/flip_demos.py                                  # 15 rollouts x 3 families x 2 pages
#   python recipes/flip_demos.py flip.rollouts=2 flip.pages=[small]   # quick look
#   python recipes/flip_demos.py recorder=off                      # no MCAP recording
defaults:
  - flip_demos_schema
  - env: page_flip
  - recorder: mcap
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
recorder:                         # one recording per page size: recordings/flip_demos_<page>.mcap
  file: flip_demos.mcap
  multirate:                      # BioTac P_ac: 22 samples per 10 ms step, each its own 2200 Hz message
    tactile/pac: {axis: -1, rate_hz: 2200.0}
flip:
  rollouts: 15                    # §2.4.3 / fig. 2.3: 15 rollouts of each family
  pages: [small, large]
  families: [semi_circular, warping, aggressive]
