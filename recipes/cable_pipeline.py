"""The cable mission end to end (dissertation ch. 3): collect -> RSSM -> latent SVGP -> closed-loop MPC from touch.

    python recipes/cable_pipeline.py                                   # default size: ~15 min on 2 cores
    python recipes/cable_pipeline.py resume=true hydra.run.dir=<run>   # skip finished stages, resume the rest
    python recipes/cable_pipeline.py 'stages.mpc=["loop.episodes=20", "modes=[fast,exact]"]'

Afterwards open <run>/mpc/plots/latent_plans.png (fig. 3.12), <run>/mpc/plots/plan_consistency.png (fig. 3.13),
<run>/world_model/plots/latent_space.png and <run>/mpc/recordings/run_mpc.mcap (Foxglove); <run>/summary.json.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import cable_pipeline_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="cable_pipeline", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(cable_pipeline_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
