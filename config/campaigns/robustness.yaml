# The robustness campaign: every deflection controller on 500 held-out draws of lab-spread,
# on the paper's three experiments at full length. Held-out draws are never used for tuning;
# tune on `design` (a campaign with `purpose: tuning` refuses held-out).
# 500 draws x 4 controllers x 3 experiments = 6000 points and 500 calibrations; resumable:
#   vo2rig campaign config/campaigns/robustness.yaml --out campaigns/robustness
# (run the same command again after a kill: only the missing points are computed; add a
# controller, e.g. cascade, to `controllers` and run it again into the same directory: only
# its points, and for cascade its per-draw designs, are computed)
description: >
  Robustness over lab-spread: 500 held-out draws x pid, hinf-paper, hinf, hinf-integral x
  step, multisine, multisine-noise.
family: ../families/lab-spread.yaml
seed_set: held-out
draws: 500
purpose: report
controllers: [pid, hinf-paper, hinf, hinf-integral]
baseline: pid
baselines: [pid, hinf-paper]   # paired shares against each (issue 17: better than both)
experiments: [step, multisine, multisine-noise]
noise_seeds: [1]
