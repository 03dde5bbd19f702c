# recipes/train_world_model.py: a latent world model of touch (§3.4.3-3.4.5) from a collect run.
#   python recipes/train_world_model.py model=rssm data.buffer=outputs/collect/<date>/<time>/buffer
#   python recipes/train_world_model.py model=static data.recordings=<collect run>/recordings
#   python recipes/train_world_model.py -m model=rssm,static seed=0,1,2 data.buffer=...   # fig. 3.11 sweep
# model=rssm additionally trains the latent SVGP (conf/latent_gp) on the RSSM's latents; model=static uses its
# jointly trained transition SVGP. Schema: tactrl.config.TrainWorldModelRecipeConfig.
defaults:
  - train_world_model_schema
  - model: rssm
  - world_model: ${model}
  - latent_gp: svgp
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
data:
  window: 50             # §3.4.2
  val_fraction: 0.2      # §3.4.2
eval:
  windows: [30, 40, 50]  # §3.4.5
  sequences: 50000       # §3.4.5
