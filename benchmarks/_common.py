"""Shared by the benchmark scripts (not a benchmark: `make bench` runs benchmarks/b*.py only)."""

from __future__ import annotations

import json
from collections.abc import Callable


def emitter(bench: str) -> Callable[..., None]:
    """`emit(**row)`: print one result as a JSON line tagged with the benchmark's name."""

    def emit(**row) -> None:
        print(json.dumps({"bench": bench, **row}, sort_keys=True), flush=True)

    return emit
