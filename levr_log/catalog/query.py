"""`--catalog FILE --where SQL`: the sessions whose catalog rows match, by DuckDB over the Parquet file.

The expression is SQL as written (`verdict = 'keep' AND task LIKE '%cube%'`), evaluated over the
session rows only (`kind = 'session'`); a bad one is one sentence naming DuckDB's complaint.
"""

from __future__ import annotations

from pathlib import Path

from levr_log.errors import UserError

_INSTALL = "--catalog needs DuckDB: install levr with its cluster extra (pip install -e '.[cluster]')"


def select_sessions(catalog: Path, where: str | None) -> list[Path]:
    """Session paths of `catalog` matching `where` (all sessions without one), sorted by path."""
    try:
        import duckdb
    except ImportError:
        raise UserError(_INSTALL) from None
    if not Path(catalog).is_file():
        raise UserError(f"{catalog}: no such catalog; build one with `levr catalog DIR --out {catalog}`")
    cond = (where or "").strip() or "TRUE"
    if ";" in cond:
        raise UserError(f"--where {where!r}: one SQL expression, without ';'")
    con = duckdb.connect()
    try:
        literal = "'" + str(catalog).replace("'", "''") + "'"  # (a view cannot take a prepared parameter)
        con.execute(f"CREATE VIEW catalog AS SELECT * FROM read_parquet({literal}) WHERE kind = 'session'")
        rows = con.execute(f"SELECT path FROM catalog WHERE ({cond}) ORDER BY path").fetchall()
    except duckdb.Error as e:
        raise UserError(f"--where {where!r} is not a valid condition on {catalog}: {_said(e)}") from None
    finally:
        con.close()
    paths = [Path(p) for (p,) in rows]
    if not paths:
        raise UserError(f"no session in {catalog} matches --where {where!r}")
    gone = [p for p in paths if not p.is_file()]
    if gone:
        raise UserError(f"{gone[0]} is in {catalog} but no longer exists; rebuild the catalog")
    return paths


def _said(e: Exception) -> str:
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip() and not ln.strip().startswith("LINE ")]
    said = lines[0] if lines else type(e).__name__
    hint = next((ln for ln in lines[1:] if ln.startswith("Candidate")), "")
    return f"{said} ({hint})" if hint else said
