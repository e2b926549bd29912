kind: sweep
description: >
  First-order reversal curves: from the cold state, heat to a reversal temperature inside the
  transition and cool back below it, for reversals spread across the transition
  (20 -> 60 -> 30 -> 64 -> 30 -> 67 -> 30 -> 70 -> 30 -> 73 -> 30 -> 78 -> 20 C). Each descent traces
  E(alpha, beta) of the Preisach models for one alpha; the hysteresis-aware models' weights are
  fitted on them (with the major loop). `sweep-minor` stays the separate validation set.
controllers: [temperature-pid]
default_controller: temperature-pid
params:
  start_C: 20.0
  turning_points_C: [60.0, 30.0, 64.0, 30.0, 67.0, 30.0, 70.0, 30.0, 73.0, 30.0, 78.0]
  rate_C_per_s: 0.1
  hold_s: 10.0
  settle_s: 60.0
