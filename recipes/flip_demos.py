"""Roll out the three page-flipping demonstration families of dissertation §2.4.3 on both page sizes and plot
what the BioTacs felt (fig. 2.3 in sim) and how far the binder moved.

    python recipes/flip_demos.py
    python recipes/flip_demos.py flip.rollouts=2 flip.pages=[small] seed=3
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import flip_demos_run

register_configs()


@hydra.main(config_path="../conf", config_name="flip_demos", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return flip_demos_run(cfg, HydraConfig.get().runtime.output_dir)


if __name__ == "__main__":
    main()
