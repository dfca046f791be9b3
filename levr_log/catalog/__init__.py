"""`levr catalog`: one Parquet row per session and derived file, and `--where` selections over it (DuckDB)."""

from levr_log.catalog.build import build_catalog
from levr_log.catalog.query import select_sessions

__all__ = ["build_catalog", "select_sessions"]
