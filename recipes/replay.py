"""Train and evaluate from recordings: rebuild a replay buffer, re-run recorded actions, channel statistics.

    python recipes/replay.py recordings=outputs/collect/<date>/<time>/recordings
    python recipes/replay.py recordings=run.mcap rerun_episodes=-1
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import replay_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="replay", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(replay_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
