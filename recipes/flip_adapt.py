"""Adapt a learned page flip to a new page size from touch alone (dissertation §2.5.3-2.5.4): perceptual coupling
(eq. 2.21) of a large-page nominal's DMP, learned by policy search to reproduce the nominal tactile traces (eq. 2.22).

    python recipes/flip_adapt.py nominal=<flip_nominal run>
    python recipes/flip_adapt.py nominal=<run> goal=learned
    python recipes/flip_adapt.py -m nominal=<run> seed=0,1,2 representation=apical,pca
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.learning import flip_adapt_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="flip_adapt", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(flip_adapt_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
