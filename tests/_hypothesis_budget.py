"""How many examples a property test runs: its own number, capped in `make test-fast`.

A test that sets `max_examples` itself overrides the Hypothesis profile, so the fast tier's
cap (`VO2RIG_HYPOTHESIS_PROFILE=fast`) reaches those tests only through `examples(n)`.
The full suite and CI run every test's own number.
"""

from __future__ import annotations

import os

FAST_MAX_EXAMPLES = 15
FAST = os.environ.get("VO2RIG_HYPOTHESIS_PROFILE") == "fast" and not os.environ.get("CI")


def examples(n: int) -> int:
    """`n`, or the fast tier's cap when that is smaller."""
    return min(n, FAST_MAX_EXAMPLES) if FAST else n
