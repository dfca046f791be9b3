"""The guard that holds every property test in `make test` to derandomised examples and no database
(tests/hypothesis_profiles.py), tried on a throwaway test file in a pytest run of its own."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

TESTS = '''
from hypothesis import given, settings, strategies as st
from hypothesis.database import InMemoryExampleDatabase

@given(st.integers())
def test_inherits_the_profile(x):
    assert isinstance(x, int)

@settings(max_examples=5)
@given(st.integers())
def test_own_settings_inherit_the_profile(x):
    assert isinstance(x, int)

@settings(derandomize=False)
@given(st.integers())
def test_random_again(x):
    pass

@settings(database=InMemoryExampleDatabase())
@given(st.integers())
def test_with_a_database(x):
    pass

def test_not_a_property():
    pass
'''


def _run(pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch, soak: bool = False) -> pytest.RunResult:
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    if soak:
        monkeypatch.setenv("LEVR_HYPOTHESIS", "soak")
    else:
        monkeypatch.delenv("LEVR_HYPOTHESIS", raising=False)
    pytester.makepyfile(test_props=TESTS)
    return pytester.runpytest_subprocess("-p", "tests.hypothesis_profiles", "-p", "no:cacheprovider", "-rA")


def test_the_guard_fails_a_test_that_would_draw_other_examples_next_run(pytester, monkeypatch):
    r = _run(pytester, monkeypatch)
    r.assert_outcomes(passed=3, errors=2)
    out = r.stdout.str()
    assert "test_random_again runs Hypothesis with derandomize=False" in out
    assert "test_with_a_database runs Hypothesis with an example database (InMemoryExampleDatabase)" in out
    assert r.ret != 0


def test_soak_runs_only_the_property_tests_randomised(pytester, monkeypatch):
    r = _run(pytester, monkeypatch, soak=True)
    # The guard stands down (soak is random on purpose); the plain test is deselected.
    r.assert_outcomes(passed=4, deselected=1)
