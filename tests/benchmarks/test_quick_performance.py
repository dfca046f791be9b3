"""B1–B8 (capture, retargeting, latency, export, replay, decode, hand quality, IK) at smoke size."""

from pathlib import Path

import pytest

from tests.benchmarks.quick import SCRIPTS, number, run_quick, scripts

pytestmark = pytest.mark.slow
HERE = scripts(1, 8)


def test_every_benchmark_is_run_by_one_of_the_two_files():
    numbers = [number(p) for p in SCRIPTS]
    assert len(numbers) == len(set(numbers)) >= 15  # one script per benchmark number
    assert sorted(scripts(1, 8) + scripts(9, 99)) == sorted(SCRIPTS)


@pytest.mark.parametrize("script", HERE, ids=[p.stem for p in HERE])
def test_quick_run_exits_zero(script: Path, tmp_path: Path):
    run_quick(script, tmp_path)
