# recipes/replay.py: train and evaluate from recordings (DESIGN §1).
#   python recipes/replay.py recordings=outputs/collect/<date>/<time>/recordings
#   python recipes/replay.py recordings=run.mcap rerun_episodes=-1 topics='[/observation,/action]'
defaults:
  - replay_schema
  - run_dirs
  - _self_

recordings: ???
slice_len: 50
rerun_episodes: 2
