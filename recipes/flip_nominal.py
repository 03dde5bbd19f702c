"""Learn a nominal page flip from touch (dissertation §2.5.2): a warping demonstration's DMP refined by policy search
(MORE, or CMA-ES as the baseline) under the tactile + binder reward of eq. 2.15-2.20.

    python recipes/flip_nominal.py
    python recipes/flip_nominal.py -m page=small,large seed=0,1,2
    python recipes/flip_nominal.py search=cmaes
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.learning import flip_nominal_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="flip_nominal", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(flip_nominal_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
