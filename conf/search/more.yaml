# MORE policy search (tactrl.search.MORE; dissertation §2.4.2, §2.5.2). The initial N(mean, cov) and the seed come
# from the recipe (the DMP's weights, learning.exploration_rad, seed).
_target_: tactrl.search.MORE
epsilon: 0.1                      # §2.5.2: KL bound per update
beta: 0.075                       # §2.5.2: entropy bound per update (nats lost at most; tactrl/search/_more.py)
initial_pool: 40                  # §2.5.2: 40 rollouts of the initial distribution fill the pool
samples_per_update: 5             # §2.5.2: then an update every five rollouts
pool_size: 40
surrogate: full
reward_transform: standardize
curvature: project
seed: null                        # null: the recipe's seed
