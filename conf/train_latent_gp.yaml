# recipes/train_latent_gp.py: the latent SVGP (§3.3.1.1, §3.4.4) on a trained world model's latent trajectories.
#   python recipes/train_latent_gp.py checkpoint=outputs/train_world_model/<date>/<time>
# Data, split and window are those of the world model's run. Schema: tactrl.config.TrainLatentGPRecipeConfig.
defaults:
  - train_latent_gp_schema
  - latent_gp: svgp
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
