# CMA-ES (pycma, tactrl.search.CMAES) baseline behind MORE's ask/tell interface, on the same rollout budget. The
# initial N(mean, cov) and the seed come from the recipe, as for MORE.
_target_: tactrl.search.CMAES
popsize: null                 # null: pycma's 4 + floor(3 ln D) (13 for the 30 DMP weights)
seed: null                    # null: the recipe's seed
