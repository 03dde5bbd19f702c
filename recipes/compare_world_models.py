"""Static vs sequential inference model over three seeds (dissertation §3.4.5, fig. 3.11).

A multirun of the train_world_model job (model=rssm,static x seed=0,1,2, conf/compare_world_models.yaml) whose
end-of-sweep callback pools the validation errors into fig. 3.11 and summary.json in the sweep folder.

    python recipes/compare_world_models.py data.buffer=outputs/collect/<date>/<time>/buffer
    python recipes/compare_world_models.py data.buffer=... hydra.sweeper.params.seed=0,1   # fewer seeds
    python recipes/compare_world_models.py data.buffer=... resume=true hydra.sweep.dir=<sweep>   # continue
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from tactrl.config import register_configs
from tactrl.data import train_world_model_run
from tactrl.recipe import run_job

register_configs()


@hydra.main(config_path="../conf", config_name="compare_world_models", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    return run_job(train_world_model_run, cfg)  # a bad value or input: one line naming the key or file, exit 2


if __name__ == "__main__":
    main()
