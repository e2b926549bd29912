kind: sweep
description: >
  Minor loops inside the major one (20 -> 70 -> 55 -> 75 -> 40 -> 85 -> 20 C): the validation
  recording for self-sensing models, never used for fitting.
controllers: [temperature-pid]
default_controller: temperature-pid
params:
  start_C: 20.0
  turning_points_C: [70.0, 55.0, 75.0, 40.0, 85.0]
  rate_C_per_s: 0.05
  hold_s: 30.0
  settle_s: 120.0
