"""A pytest plugin for ``benchmarks/mutation.py``: the hypothesis profile ``mutation``.

Loaded with ``-p mutation_profile`` (before the tests' conftest, which then loads the profile
named by ``HYPOTHESIS_PROFILE``): as many examples as CI's profile, derandomised so that the
mutation table is the same from run to run, no example database, and no shrinking — a mutant
is killed by the first failing example, and shrinking one can take minutes.
"""

from hypothesis import HealthCheck, Phase, settings

settings.register_profile(
    "mutation", max_examples=60, deadline=None, derandomize=True, database=None,
    phases=(Phase.explicit, Phase.generate),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
