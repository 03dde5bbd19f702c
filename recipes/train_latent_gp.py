"""Train the latent SVGP dynamics (dissertation §3.3.1.1, §3.4.4) on a trained world model's latent trajectories.

    python recipes/train_latent_gp.py checkpoint=outputs/train_world_model/<date>/<time>
    python recipes/train_latent_gp.py -m checkpoint=<run> seed=0,1,2
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import train_latent_gp_run

register_configs()


@hydra.main(config_path="../conf", config_name="train_latent_gp", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return train_latent_gp_run(cfg, HydraConfig.get().runtime.output_dir)


if __name__ == "__main__":
    main()
