# recipes/compare_world_models.py: fig. 3.11 (§3.4.5) — both inference models x three seeds, pooled.
#   python recipes/compare_world_models.py data.buffer=outputs/collect/<date>/<time>/buffer
# A multirun of train_world_model (each job a full run folder: checkpoints/, metrics/, plots/, summary.json);
# the callback writes plots/fig3_11_open_loop_errors.png and summary.json into the sweep folder.
defaults:
  - train_world_model
  - _self_

threads: 1               # two joblib workers share the 2-core machine
progress: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      model: rssm,static
      seed: 0,1,2          # §3.4.3: three random seeds
  callbacks:
    compare:
      _target_: tactrl.data.CompareWorldModels
