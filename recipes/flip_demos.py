"""Roll out the three page-flipping demonstration families of dissertation §2.4.3 on both page sizes and plot
what the BioTacs felt (fig. 2.3 in sim) and how far the binder moved.

    python recipes/flip_demos.py
    python recipes/flip_demos.py flip.rollouts=2 flip.pages=[small] seed=3
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import flip_demos_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="flip_demos", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(flip_demos_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
