"""Train the latent SVGP dynamics (dissertation §3.3.1.1, §3.4.4) on a trained world model's latent trajectories.

    python recipes/train_latent_gp.py checkpoint=outputs/train_world_model/<date>/<time>
    python recipes/train_latent_gp.py -m checkpoint=<run> seed=0,1,2
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import train_latent_gp_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="train_latent_gp", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(train_latent_gp_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
