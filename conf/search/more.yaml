# MORE (§2.4.2, eq. 2.7-2.14) with the settings of §2.5.2. Schema: tactrl.config.MORESearchConfig.
# The recipe instantiates it with the initial distribution: instantiate(cfg.search, mean=..., cov=...).
defaults:
  - more_schema
  - _self_

epsilon: 0.1                  # §2.5.2: KL bound per update (nats)
beta: 0.075                   # §2.5.2: entropy loss per update (nats), H(pi) >= H(q) - beta
initial_pool: 40              # §2.5.2: 40 rollouts of the initial distribution fill the sample buffer
samples_per_update: 5         # §2.5.2: then one update every five rollouts
pool_size: 40                 # §2.5.2: the 40-sample buffer (most recent kept)
surrogate: auto               # auto (leave-one-out choice per update) | full | diagonal | isotropic
ridge: null                   # null: penalty chosen by leave-one-out error (tactrl/search/_surrogate.py)
reward_transform: standardize # standardize | rank
curvature: project            # project | constrain
seed: null
