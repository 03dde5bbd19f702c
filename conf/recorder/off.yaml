# No recording. Schema: tactrl.config.RecorderConfig.
defaults:
  - recorder_schema
  - _self_
kind: "off"
