# Latent SVGP dynamics (dissertation §3.3.1.1, §3.4.4) on the world model's latent trajectories.
# Schema: tactrl.config.LatentGPConfig.
defaults:
  - svgp_schema
  - _self_

num_inducing: 100      # §3.4.4
lr: 5.0e-3             # §3.4.4
epochs: 40             # §3.4.4
val_every: 2           # §3.4.4
predicts_increment: true
