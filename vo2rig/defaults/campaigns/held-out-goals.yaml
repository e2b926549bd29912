# The control goals on films unlike the one cascade's defaults were tuned on: `cascade` and
# the paper's `hinf-paper` (the paired baseline) on 300 held-out draws of `structure-spread`
# (four hysteresis structures), step and multisine at full length, noise seed 1. Each draw is
# calibrated as `vo2rig calibrate` does (reversal curves, minor loops: the self-sensing model
# is chosen on validation) and cascade is designed on its own calibration.
# The lab-spread half of the goals: held-out-goals-lab.yaml. Results:
# docs/results/campaigns.md.
#   vo2rig campaign config/campaigns/held-out-goals.yaml --out campaigns/held-out-goals
description: >
  Goals on structure-spread: 300 held-out draws x cascade, hinf-paper x step, multisine.
family: ../families/structure-spread.yaml
seed_set: held-out
draws: 300
purpose: report
controllers: [cascade, hinf-paper]
baseline: hinf-paper
baselines: [hinf-paper]
experiments: [step, multisine]
noise_seeds: [1]
engine: batch
