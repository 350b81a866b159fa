"""Statistics of success counts, shared by the simulator's expert checks and the evaluation.

:func:`wilson_interval` is the confidence interval every success rate in the reports and the
``xembody sim expert`` table carries. Pure Python: importing it loads nothing else.
"""

from __future__ import annotations

import math


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95% for z = 1.96); stays inside [0, 1] and is
    sensible at 0 or all successes, unlike the normal approximation. ``(0, 1)`` for no trials."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)
