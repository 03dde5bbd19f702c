"""Train a latent world model of touch (dissertation §3.4.3-3.4.4) on a collect run's data.

    python recipes/train_world_model.py model=rssm data.buffer=outputs/collect/<date>/<time>/buffer
    python recipes/train_world_model.py model=static data.recordings=<collect run>/recordings
    python recipes/train_world_model.py resume=true hydra.run.dir=<run>          # continue a killed run
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import train_world_model_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="train_world_model", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(train_world_model_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
