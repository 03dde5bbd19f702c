# recipes/run_mpc.py: closed-loop latent MPC from touch (dissertation §3.4.6) on a trained world model + latent SVGP.
#   python recipes/run_mpc.py checkpoint=outputs/train_world_model/<date>/<time>
#   python recipes/run_mpc.py checkpoint=<run> modes=[fast,exact]             # both planner modes, same pairs
#   python recipes/run_mpc.py checkpoint=<run> planner.receding=first loop.max_iterations=375   # re-plan every step
#   python recipes/run_mpc.py resume=true hydra.run.dir=<run>                  # continue after the last episode
# Writes summary.json (success_rate, median_iterations, final_error {d_mm, alpha_deg}, solve_ms {mode: {median, p95}}),
# plots/latent_plans.png (fig. 3.12), plots/plan_consistency.png (fig. 3.13), recordings/run_mpc.mcap (plan channels),
# metrics/. Schema: tactrl.config.RunMPCRecipeConfig.
defaults:
  - run_mpc_schema
  - env: cable
  - planner: mpc
  - recorder: mcap
  - logger: csv
  - run_dirs
  - override hydra/launcher: joblib
  - _self_

seed: 0
env:
  world:
    episode_steps: 1000     # one episode holds 3 positioning moves and up to loop.max_iterations plans of 25 steps
planner:
  receding: plan            # §3.4.6: each MPC iteration sends the whole plan (planner.mode=exact reaches more goals
                            # this way: the fast mode's real-time iteration is made for receding=first)
  max_speed_m_per_s: 0.03   # the box |u_j| <= 0.03/sqrt(2): within the §3.4.2 3 cm/s the models were trained on
recorder:
  file: run_mpc.mcap
loop:
  episodes: 20
  tolerance: 0.1            # latent units; §3.4.6 gives no value
  max_iterations: 15
