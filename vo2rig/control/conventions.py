"""The one place the rig's actuator sign convention enters the control code.

Negative Peltier current heats, so the thermal plant's static gain is
negative: A(s) = Pade(s) * (PLANT_SIGN * A0) / (tau s + 1) with A0 = 50 C/A > 0.

Who uses it, and why nowhere else needs to know:

* `vo2rig.control.models` builds the design plant with gain ``PLANT_SIGN * A0``,
  so every synthesised controller (H-infinity) comes out with the sign that is
  applied to the rig, as does the paper's Eq. (11), whose gain of -918 already
  includes it.
* `vo2rig.control.laws.PidLaw` multiplies the paper's positive PID gains by
  ``PLANT_SIGN`` (a positive tracking error, deflection below the reference,
  must drive the heating, i.e. negative, current).

Everything downstream (discrete coefficients, run records, the `design`
report) is "current command in A as applied to the rig".
"""

from __future__ import annotations

from typing import Final

PLANT_SIGN: Final[float] = -1.0
"""Sign of d(temperature)/d(current) at steady state: negative current heats."""
