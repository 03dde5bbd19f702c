"""Collect tactile interaction data (dissertation §3.4.2) into a replay buffer on disk.

    python recipes/collect.py env=cable seed=3 collect.rollouts=4
    python recipes/collect.py -m seed=0,1
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import collect_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="collect", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(collect_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
