# MCAP recording of every collected step into <run>/recordings/ (tactrl.record.Recorder): one channel per
# key, protobuf schemas Foxglove decodes, crash-safe 64 KiB chunks. Schema: tactrl.config.RecorderConfig.
defaults:
  - recorder_schema
  - _self_
kind: mcap
file: collect.mcap
chunk_kib: 64          # measured in the issue: 64 KiB chunks lose ~30 messages on SIGKILL, 1 MiB ~1,000
compression: zstd      # zstd | lz4 | none
crc: true
fsync: false
time_key: time/sim
exclude: []
multirate: {}          # e.g. {tactile/pac: {axis: -1, rate_hz: 2200}} for BioTac P_ac (page world)
