# A handful of lab-spread draws on shortened experiments: the campaign machinery end to end
# in well under a minute (tests and CI run it). Not a result: see robustness.yaml.
description: >
  Smoke test of the campaign runner: 3 design draws x 2 controllers x step, multisine
  (shortened).
family: ../families/lab-spread.yaml
seed_set: design
draws: 3
controllers: [pid, hinf]
baseline: pid
experiments: [step, multisine]
overrides:
  step: {hold_s: 10.0, initial_s: 60.0, settle_s: 3.0}
  multisine: {duration_s: 100.0, initial_s: 60.0}
noise_seeds: [1]
