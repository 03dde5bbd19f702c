"""Test-wide setup."""

import tactrl  # noqa: F401  (first: picks an offscreen MUJOCO_GL before torchrl imports mujoco)
import torch

torch.set_num_threads(1)  # the suite runs on 2 cores; small tensors gain nothing from threads
