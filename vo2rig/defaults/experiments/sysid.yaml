kind: sysid
description: >
  Open-loop current steps from 0 A as in Table I; gain, time constant and dead time are fitted
  from the recording.
controllers: [open-loop]
default_controller: open-loop
params:
  currents_A: [-0.2, -0.4, -0.6, -0.8]
  hold_s: 200.0
  rest_s: 200.0
