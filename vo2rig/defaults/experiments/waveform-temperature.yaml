kind: waveform
description: >
  Your own temperature reference (C) under the RTD's PID, as an expression of t: a ramp from
  30 C to 60 C over 300 s, then held.
controllers: [temperature-pid]
default_controller: temperature-pid
params:
  mode: temperature
  expression: "30 + min(t, 300) / 10"
  duration_s: 400.0
