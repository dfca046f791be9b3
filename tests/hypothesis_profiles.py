"""Hypothesis in levr's suite: the same examples on every run, and the random search kept for `make soak`.

`make test` must give one verdict per commit. Hypothesis draws fresh examples each run unless told
otherwise, so the `levr` profile derandomises every property test (examples derived from the test's
own source), keeps no example database between runs, and turns off the one health check that
measures the machine's speed. A test's own `@settings(...)` inherits all of that; the guard below
fails any test whose *effective* settings (what Hypothesis will run it with) are not derandomised
or carry a database, so a per-test override cannot quietly bring the randomness back.

`LEVR_HYPOTHESIS=soak` (what `make soak` sets) selects the property tests only and runs each with
`SOAK_FACTOR` times its examples, randomised, printing the reproduction blob of any failure. What
the soak finds is added to the test as an explicit `@example(...)`, which `make test` then runs
every time.

Loaded from tests/conftest.py; a plugin module (`-p tests.hypothesis_profiles`) so that the
guard's own test can load it into a pytester run.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

PROFILE = "levr"
SOAK_PROFILE = "levr-soak"
SOAK_FACTOR = int(os.environ.get("LEVR_SOAK_FACTOR", "20"))

settings.register_profile(
    PROFILE,
    derandomize=True,
    database=None,
    # The examples' results are what the tests assert, never their speed: no deadline, and no
    # "too slow" health check (it times data generation, which a busy machine fails).
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=False,
)
settings.register_profile(SOAK_PROFILE, parent=settings.get_profile(PROFILE), derandomize=False, print_blob=True)

SOAK = os.environ.get("LEVR_HYPOTHESIS", "") == "soak"
settings.load_profile(SOAK_PROFILE if SOAK else PROFILE)


def effective_settings(item: pytest.Item) -> settings | None:
    """The settings Hypothesis will run this test with, or None when it is not a property test."""
    fn = getattr(item, "obj", None)
    if not getattr(fn, "is_hypothesis_test", False):
        return None
    return getattr(fn, "_hypothesis_internal_use_settings", None) or settings.default


def not_deterministic(s: settings) -> str:
    """Why these settings would draw different examples on another run ('' when they would not)."""
    why = []
    if not s.derandomize:
        why.append("derandomize=False")
    if s.database is not None:
        why.append(f"an example database ({type(s.database).__name__})")
    return " and ".join(why)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not SOAK:
        return
    keep, drop = [], []
    for item in items:
        s = effective_settings(item)
        if s is None:
            drop.append(item)
            continue
        fn = item.obj
        fn._hypothesis_internal_use_settings = settings(
            s, derandomize=False, database=None, print_blob=True, max_examples=s.max_examples * SOAK_FACTOR)
        keep.append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
    items[:] = keep


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    s = effective_settings(item)
    if s is None or SOAK:
        return
    why = not_deterministic(s)
    if why:
        pytest.fail(f"{item.nodeid} runs Hypothesis with {why}: `make test` must draw the same examples on "
                    f"every run (leave derandomize and database to the '{PROFILE}' profile in "
                    f"tests/hypothesis_profiles.py; random search belongs in `make soak`)", pytrace=False)
