# The nominal plant family: exactly the rig of config/rig.yaml, every parameter fixed at its
# value there (a parameter not listed under `parameters` is fixed at the base's value). Draws
# differ only in the noise seeds a campaign gives them.
description: >
  The simulated rig of config/rig.yaml, unchanged (every draw is the same rig).
base: ../rig.yaml
seed_sets:
  design: 16001
  held-out: 16002
parameters: {}
