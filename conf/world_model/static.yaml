# Static inference model (dissertation §3.3.4.1, §3.4.3): VAE encoder/decoder + transition SVGP, trained jointly.
# Schema: tactrl.config.StaticModelConfig.
defaults:
  - static_schema
  - _self_

kind: static
latent_dim: 2                       # §3.4.3
encoder_cells: [512, 256, 128]      # table 3.1 (read as 260 -> 512 -> 256 -> 128 -> (mu, sigma))
decoder_cells: [128, 256, 512]      # table 3.2 (read as 2 -> 128 -> 256 -> 512 -> 260)
num_inducing: 300                   # §3.4.3
epochs: 30                          # §3.4.3
lr: 5.0e-4                          # §3.4.3: networks
lr_gp: 1.0e-3                       # §3.4.3: GP
val_every: 2                        # §3.4.3
