"""B9–B16 (crashes, fuzzing, soak, async inference, Ray, replay ceiling, the policy loop, damaged
files) at smoke size."""

from pathlib import Path

import pytest

from tests.benchmarks.quick import run_quick, scripts

pytestmark = pytest.mark.slow
HERE = scripts(9, 99)


@pytest.mark.parametrize("script", HERE, ids=[p.stem for p in HERE])
def test_quick_run_exits_zero(script: Path, tmp_path: Path):
    run_quick(script, tmp_path)
