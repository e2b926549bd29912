kind: sweep
description: >
  The self-sensing calibration cycle: temperature held by a PID on the RTD (the paper's DAQ
  mode 1), 20 -> 85 -> 20 C, slow enough to be quasi-static.
controllers: [temperature-pid]
default_controller: temperature-pid
params:
  start_C: 20.0
  turning_points_C: [85.0]
  rate_C_per_s: 0.05
  hold_s: 60.0
  settle_s: 120.0
