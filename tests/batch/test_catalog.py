"""`levr catalog`: the right row per session and derived file; `--where` (DuckDB over the Parquet)
selects exactly the matching sessions; bad input is one sentence. And the engine's refusal promise."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from levr_log.batch import BatchRefused, Task, engine
from levr_log.catalog import select_sessions
from levr_log.cli import _chosen
from levr_log.errors import UserError
from levr_log.export.provenance import read_provenance
from levr_log.log.metadata import file_sha256
from levr_log.retarget import load_params
from tests.fixtures.sessions import build_session


def levr(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    e = {**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "levr_log.cli", *args], capture_output=True, text=True,
                          timeout=600, env=e)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    (d / "day2").mkdir()
    paths = {
        "good": build_session(d / "good.mcap", seconds=1.5, retarget=True, task="pick the orange cube"),
        "gappy": build_session(d / "day2" / "gappy.mcap", seconds=2.0, retarget=True, task="pick the orange cube",
                               tracking_gaps=((0.4, 1.2),)),
        "wave": build_session(d / "day2" / "wave.mcap", seconds=1.5, retarget=True, task="wave hello", seed=3),
    }
    r = levr("retarget", str(paths["good"]))
    assert r.returncode == 0, r.stderr
    paths["derived"] = d / "good.retarget.mcap"
    (d / ".half.mcap.123.partial").write_bytes(b"not a file anyone finished")  # never catalogued
    cat = d / "catalog.parquet"
    r = levr("catalog", str(d), "--out", str(cat), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert "3 sessions (1 discard, 2 keep) and 1 derived files" in r.stdout
    return d, paths, cat


def test_one_row_per_session_and_derived_file_with_its_verdict_and_derived_files(corpus):
    _, paths, cat = corpus
    rows = {r["name"]: r for r in pq.read_table(cat).to_pylist()}
    assert sorted(rows) == ["gappy.mcap", "good.mcap", "good.retarget.mcap", "wave.mcap"]
    for key in ("good", "gappy", "wave", "derived"):
        p = paths[key]
        r = rows[p.name]
        assert r["path"] == str(p.resolve()) and r["sha256"] == file_sha256(p) and r["size_bytes"] == p.stat().st_size
    good, gappy, derived = rows["good.mcap"], rows["gappy.mcap"], rows["good.retarget.mcap"]
    assert good["kind"] == "session" and good["verdict"] == "keep" and good["reasons"] == []
    assert good["task"] == "pick the orange cube" and good["embodiment"] == "franka_xhand" and good["host"]
    assert 1.4 < good["duration_s"] < 1.6 and good["hand_frames"] > 90
    assert gappy["verdict"] == "discard" and any("right hand dropouts" in why for why in gappy["reasons"])
    params = load_params()  # the default set, which the fixture retargeted with
    assert derived["kind"] == "retarget" and derived["source_sha256"] == good["sha256"]
    assert derived["params_hash"] == params.hash and derived["params_name"] == params.name
    assert good["derived"] == [{"kind": "retarget", "path": str(paths["derived"].resolve()), "params_hash": params.hash}]
    assert rows["wave.mcap"]["derived"] == [] and rows["wave.mcap"]["task"] == "wave hello"


def test_where_exports_exactly_the_selected_sessions(corpus, tmp_path):
    _, paths, cat = corpus
    root = tmp_path / "ds"
    r = levr("export", "--catalog", str(cat), "--where", "verdict = 'keep' AND task LIKE '%cube%'",
             "--repo-id", "levr-test/where", "--root", str(root))
    assert r.returncode == 0, r.stderr
    prov = read_provenance(root)
    assert [s["file"] for s in prov["sessions"]] == ["good.mcap"]
    assert [e["session"] for e in prov["episodes"]] == ["good.mcap"]


def test_a_bad_where_or_catalog_is_one_sentence(corpus, tmp_path):
    d, paths, cat = corpus
    r = levr("retarget", "--catalog", str(cat), "--where", "verdict = = 'keep'", "--out", str(tmp_path))
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines() == [f"levr: --where \"verdict = = 'keep'\" is not a valid condition on {cat}: "
                                             'Parser Error: syntax error at or near "="'], r.stderr
    for where, said in [
        ("verdit = 'keep'", 'Candidate bindings: "verdict"'),
        ("verdict = 'keep'; DROP TABLE x", "without ';'"),
        ("verdict = 'nothing'", "no session in"),
    ]:
        with pytest.raises(UserError) as e:
            select_sessions(cat, where)
        assert said in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(UserError, match="^--where selects from a catalog; give --catalog FILE too$"):
        _chosen(None, None, "verdict = 'keep'")
    with pytest.raises(UserError, match="not both"):
        _chosen([paths["good"]], cat, None)
    with pytest.raises(UserError, match="no such catalog"):
        select_sessions(tmp_path / "nope.parquet", None)


def test_ray_not_installed_is_one_sentence_and_the_local_path_needs_no_ray(corpus, tmp_path):
    _, paths, _ = corpus
    fake = tmp_path / "site"
    (fake / "ray").mkdir(parents=True)
    (fake / "ray" / "__init__.py").write_text("raise ImportError('No module named ray (hidden by the test)')\n")
    env = {"PYTHONPATH": os.pathsep.join([str(fake), os.environ.get("PYTHONPATH", "")])}
    r = levr("retarget", str(paths["wave"]), "--out", str(tmp_path / "a"), "--ray", "auto", env=env)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == ["levr: --ray needs Ray: install levr with its cluster extra "
                                             "(pip install -e '.[cluster]', as make test does)"]
    r = levr("retarget", str(paths["wave"]), "--out", str(tmp_path / "b"), env=env)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "b" / "wave.retarget.mcap").exists()
    with socket.socket() as s:  # a port nothing listens on: said at once (Ray itself retries for minutes)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = levr("retarget", str(paths["wave"]), "--out", str(tmp_path / "c"), "--ray", f"127.0.0.1:{port}")
    assert r.returncode != 0 and r.stderr.strip().splitlines() == [
        f"levr: cannot reach a Ray cluster at '127.0.0.1:{port}' (Connection refused); start one with "
        "`ray start --head`, or use --ray local"]


def _maybe_refuse(x: int, progress) -> int:
    if x % 3 == 1:
        raise UserError(f"item {x} is no good")
    progress(2)
    return x * 10


@pytest.mark.parametrize("workers", [1, 2])
def test_a_refused_task_is_reported_with_its_reason_and_the_others_finish(workers):
    tasks = [Task(_maybe_refuse, i, f"s{i}.mcap", units=2) for i in range(6)]
    seen = []
    with engine(workers=workers) as eng, pytest.raises(BatchRefused) as e:
        eng.map(tasks, seen.append)
    assert str(e.value) == "2 of 6 refused — s1.mcap: item 1 is no good; s4.mcap: item 4 is no good; the other 4 finished"
    assert e.value.results == [0, None, 20, 30, None, 50] and sum(seen) == 12
