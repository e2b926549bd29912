kind: waveform
description: >
  Your own deflection reference from a CSV file (time_s, value in um), interpolated at the
  tick: `waveforms/staircase.csv`, after an unscored 120 s hold of its first value (from
  idle the film needs that long to reach the transition). Point `csv` at your own file in
  this directory (or below it).
controllers: [pid, hinf-paper, hinf, hinf-integral]
default_controller: hinf
params:
  mode: deflection
  csv: waveforms/staircase.csv
  initial_s: 120.0
