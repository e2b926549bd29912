# The robustness campaign: every deflection controller on 500 held-out draws of lab-spread,
# on the paper's three experiments at full length. Held-out draws are never used for tuning;
# tune on `design` (a campaign with `purpose: tuning` refuses held-out).
# 500 draws x 5 controllers x 3 experiments = 7500 points, 500 calibrations and 500 cascade
# designs; resumable:
#   vo2rig campaign config/campaigns/robustness.yaml --out campaigns/robustness
# (run the same command again after a kill: only the missing points are computed; add a
# controller to `controllers` and run it again into the same directory: only its points are
# computed)
description: >
  Robustness over lab-spread: 500 held-out draws x pid, hinf-paper, hinf, hinf-integral,
  cascade x step, multisine, multisine-noise.
family: ../families/lab-spread.yaml
seed_set: held-out
draws: 500
purpose: report
controllers: [pid, hinf-paper, hinf, hinf-integral, cascade]
baseline: pid
baselines: [pid, hinf-paper]   # paired shares against each (issue 17: better than both)
experiments: [step, multisine, multisine-noise]
noise_seeds: [1]
# Each draw is calibrated as `vo2rig calibrate` does by default: the major loop, the reversal
# curves (the self-sensing Preisach weights are fitted on them, and cascade's hysteresis
# model) and the minor loops (validation). `calibration: {reversal_curves: false}` costs 1/12
# of the CPU but leaves the self-sensing weights assumed and cannot run cascade.
# The points through the batch closed loops (numpy, 50 draws at once; checked against the
# scalar engine on draws of this campaign: docs/results/benchmarks.md).
engine: batch   # cascade too: each batch point with its own draw's design
