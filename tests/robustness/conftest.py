"""Robustness tests: hypothesis profiles shared by the property and fuzz tests.

`make test` runs the fast profile (a few hundred cases in total, seconds each test);
`make fuzz` sets CAMT_HYPOTHESIS_PROFILE=long for the long campaign. Deadlines are off: this
machine is shared and noisy, and a slow example is not a failure.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "fast",
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,  # make test is reproducible: the same cases on every run
)
settings.register_profile(
    "long",
    max_examples=5000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("CAMT_HYPOTHESIS_PROFILE", "fast"))
