# §3.4.2 velocity-command protocol: six 60-degree sectors, 5-degree resolution, 3 cm/s. Schema: RandomSectorsConfig.
defaults:
  - random_sectors_schema
  - _self_
speed_m_per_s: 0.03
sectors: 6
resolution_deg: 5.0
segment_s: 2.0          # a new direction every 2 s; each sector once per 12 s cycle
