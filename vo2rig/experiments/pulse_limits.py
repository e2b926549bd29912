"""The bounds of `rig-check --pulse`, apart from the check itself.

The command line names them in its help text; importing `rigcheck` for that would load the
bench (numpy, scipy, the laws) on every `vo2rig` start-up.
"""

PULSE_MAX_A = 0.5  # the largest pulse rig-check applies, whatever the limits allow
PULSE_MAX_S = 60.0  # the longest pulse `rig-check --pulse-s` accepts
