# recipes/cable_pipeline.py: the cable mission end to end (dissertation ch. 3), each stage the job of its own recipe:
#   collect (conf/collect.yaml, §3.4.2) -> world_model (conf/train_world_model.yaml, model=rssm, §3.4.4)
#   -> latent_gp (conf/train_latent_gp.yaml, §3.4.4) -> mpc (conf/run_mpc.yaml, §3.4.6).
#   python recipes/cable_pipeline.py                                  # default size: <= 15 min on 2 cores
#   python recipes/cable_pipeline.py resume=true hydra.run.dir=<run>  # finished stages skipped, the rest resumed
#   python recipes/cable_pipeline.py 'stages.collect=["collect.rollouts=260"]'    # a stage's own overrides (quoted)
# Each stage list holds that recipe's own overrides; seed, resume and the wiring (data.buffer, checkpoint,
# latent_gp_run) are set by the pipeline. Schema: tactrl.config.CablePipelineRecipeConfig.
# The default size is cut down from the paper's (260 rollouts, 26 RSSM epochs, 40 GP epochs) to fit 15 minutes.
defaults:
  - cable_pipeline_schema
  - run_dirs
  - _self_

seed: 0
stages:
  collect:
    - collect.rollouts=30            # 30 x 90 s (§3.4.2 collected 260)
    - collect.plot_fields=4
  world_model:
    - world_model.epochs=8           # §3.4.4: 26 epochs of full passes
    - world_model.batches_per_epoch=100
    - latent_gp.epochs=4             # train_world_model's own latent GP, for its §3.4.5 report only;
    - latent_gp.num_inducing=50      #   the planner uses the latent_gp stage's
    - eval.sequences=2000            # §3.4.5: 50k windows
  latent_gp:
    - latent_gp.epochs=20            # §3.4.4: 40
    - eval.sequences=2000
  mpc:
    - loop.episodes=10
    - planner.mode=exact             # §3.4.6's formulation; with whole plans it reached 20/20 goals, fast 14/20
