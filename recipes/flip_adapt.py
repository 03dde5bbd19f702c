"""Adapt a learned page flip to a new page size from touch alone (dissertation §2.5.3-2.5.4): perceptual coupling
(eq. 2.21) of a large-page nominal's DMP, learned by policy search to reproduce the nominal tactile traces (eq. 2.22).

    python recipes/flip_adapt.py nominal=<flip_nominal run>
    python recipes/flip_adapt.py nominal=<run> adapt.goal=learned
    python recipes/flip_adapt.py -m nominal=<run> seed=0,1,2 adapt.representation=apical,pca
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.learning import flip_adapt_run

register_configs()


@hydra.main(config_path="../conf", config_name="flip_adapt", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return flip_adapt_run(cfg, HydraConfig.get().runtime.output_dir)


if __name__ == "__main__":
    main()
