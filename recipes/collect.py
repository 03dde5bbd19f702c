"""Collect tactile interaction data (dissertation §3.4.2) into a replay buffer on disk.

    python recipes/collect.py env=cable seed=3 collect.rollouts=4
    python recipes/collect.py -m seed=0,1
"""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tactrl.config import ConfigError, register_configs
from tactrl.data import collect_run

register_configs()


@hydra.main(config_path="../conf", config_name="collect", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    try:
        return collect_run(cfg, HydraConfig.get().runtime.output_dir)
    except ConfigError as err:  # a value out of range: one line naming the key, no traceback
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
