# TorchRL CSVLogger under <run>/metrics/. Schema: tactrl.config.LoggerConfig.
defaults:
  - logger_schema
  - _self_
kind: csv
