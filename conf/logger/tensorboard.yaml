# TorchRL TensorboardLogger under <run>/metrics/ (needs `pip install tensorboard`).
defaults:
  - logger_schema
  - _self_
kind: tensorboard
