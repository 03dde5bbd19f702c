"""Closed-loop latent MPC from touch (dissertation §3.4.6) on a trained world model and latent SVGP.

    python recipes/run_mpc.py checkpoint=outputs/train_world_model/<date>/<time>
    python recipes/run_mpc.py checkpoint=<run> modes=[fast,exact] loop.episodes=20
    python recipes/run_mpc.py resume=true hydra.run.dir=<run>          # continue a killed run
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import run_mpc_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="run_mpc", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(run_mpc_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
