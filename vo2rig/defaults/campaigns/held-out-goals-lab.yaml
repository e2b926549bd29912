# The control goals on films unlike the one cascade's defaults were tuned on: `cascade` and
# the paper's `hinf-paper` (the paired baseline) on 150 held-out draws of `lab-spread`,
# step and multisine at full length, noise seed 1. Each draw is
# calibrated as `vo2rig calibrate` does (reversal curves, minor loops: the self-sensing model
# is chosen on validation) and cascade is designed on its own calibration.
# The structure-spread half: held-out-goals.yaml. Results:
# docs/results/campaigns.md.
#   vo2rig campaign config/campaigns/held-out-goals-lab.yaml --out campaigns/held-out-goals-lab
description: >
  Goals on lab-spread: 150 held-out draws x cascade, hinf-paper x step, multisine.
family: ../families/lab-spread.yaml
seed_set: held-out
draws: 150
purpose: report
controllers: [cascade, hinf-paper]
baseline: hinf-paper
baselines: [hinf-paper]
experiments: [step, multisine]
noise_seeds: [1]
engine: batch
