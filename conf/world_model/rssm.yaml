# Sequential inference model (dissertation §3.3.4.2, §3.4.4): RSSM with a GRU belief h and a 2-D latent x.
# Schema: tactrl.config.RSSMConfig (every key, its units and its source are documented there).
defaults:
  - rssm_schema
  - _self_

kind: rssm
latent_dim: 2          # §3.4.3
belief_dim: 8          # §3.4.4
epochs: 26             # §3.4.4
lr: 5.0e-4             # §3.4.4
val_every: 2           # §3.4.4
