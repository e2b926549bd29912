# The robustness campaign: every deflection controller on 500 held-out draws of lab-spread,
# on the paper's three experiments at full length. Held-out draws are never used for tuning;
# tune on `design` (a campaign with `purpose: tuning` refuses held-out).
# 500 draws x 4 controllers x 3 experiments = 6000 points and 500 calibrations; resumable:
#   vo2rig campaign config/campaigns/robustness.yaml --out campaigns/robustness
# (run the same command again after a kill: only the missing points are computed; add a
# controller to `controllers` and run it again into the same directory: only its points are
# computed; cascade needs `calibration.reversal_curves: true`, so a directory of its own)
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
# None of these controllers uses the hysteresis model of the reversal curves (only cascade
# does): each draw is calibrated on its major loop alone, as `vo2rig calibrate
# --no-reversal-curves` (the same self-sensing fit, 1/9 of the calibration's CPU time).
calibration: {reversal_curves: false}
# The points through the batch closed loops (numpy, 50 draws at once; checked against the
# scalar engine on draws of this campaign: README, "Campaigns").
engine: batch
