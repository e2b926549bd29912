"""Self-sensing: the cantilever's deflection estimated from the VO2 film's resistance.

- `channels`: raw board channels <-> engineering units;
- `branches`, `calibration`, `hysteresis`: the calibration fit (the paper's
  9th-degree polynomial and a hysteresis-aware Preisach model) and its figures;
- `model_file`: the validated YAML file holding both models;
- `models`, `estimator`: the allocation-free per-tick estimate with validity
  flags and the latched sensing fault.
"""
