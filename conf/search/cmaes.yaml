# CMA-ES (pycma) baseline behind MORE's ask/tell interface, on the same rollout budget.
# Schema: tactrl.config.CMAESSearchConfig. instantiate(cfg.search, mean=..., cov_or_sigma=...).
defaults:
  - cmaes_schema
  - _self_

popsize: null                 # null: pycma's 4 + floor(3 ln D)
seed: null
