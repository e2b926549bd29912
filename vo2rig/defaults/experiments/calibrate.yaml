kind: calibrate
description: >
  The self-sensing calibration's major loop as the daemon runs it (`vo2rig calibrate --daemon`):
  the `sweep` cycle, 20 -> 85 -> 20 C under the temperature PID, scored by whether the program
  was followed (85 C reached, current not clamped for long); `vo2rig calibrate --from-run` fits
  the models on its record.
controllers: [temperature-pid]
default_controller: temperature-pid
params:
  start_C: 20.0
  turning_points_C: [85.0]
  rate_C_per_s: 0.05
  hold_s: 60.0
  settle_s: 120.0
