"""retarget, render, export (and report) of 12 stand-in sessions on a real Ray cluster on loopback (a head and two
worker nodes, one CPU each): the bytes of a local run, and still those bytes when a worker node's
raylet is killed in the middle of a job."""

from __future__ import annotations

import filecmp
import os
import signal
import subprocess
import sys
import time

import pytest
import ray

from levr_log.batch import engine
from levr_log.export import ExportRequest, export
from levr_log.render import View
from levr_log.render.session import plan as render_plan
from levr_log.render.session import render_many
from levr_log.retarget import retarget_many
from levr_log.retarget.session import plan as retarget_plan
from levr_log.viz.report import report
from tests.fixtures.ray_cluster import RayCluster
from tests.fixtures.sessions import SessionSpec, build_session

SESSIONS = 12
VIEWS = (View("top", camera="overhead", width=64, height=48, fps=10),)
CAMERA_ARG = "top=overhead@64x48:10"
MERGE_GROUP = 4  # 12 shards: three merges of 4 on the workers, then those 3 (export validates the result)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    return [build_session(d / f"ep{i:02d}.mcap", SessionSpec(seconds=0.6, sim=True, retarget=True, seed=i))
            for i in range(SESSIONS)]


@pytest.fixture(scope="module")
def cluster():
    with RayCluster(workers=2, cpus=1) as c:
        yield c
    assert not c.processes(), "the cluster's processes outlived it"


@pytest.fixture(scope="module")
def driver(cluster):
    """This test process as the cluster's driver (the engines use its connection and leave it open);
    it and the CLIs it starts hold the cluster's token."""
    saved = {k: os.environ.get(k) for k in cluster.client_env}
    os.environ.update(cluster.client_env)
    ray.init(address=cluster.address, logging_level="ERROR", log_to_driver=False)
    try:
        yield cluster
    finally:
        ray.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(scope="module")
def local(corpus, tmp_path_factory):
    """The reference: everything in this process, one worker."""
    d = tmp_path_factory.mktemp("local")
    jobs, _ = retarget_plan(corpus, None, d / "retarget")
    retarget_many(jobs)
    rjobs, _ = render_plan(corpus, VIEWS, d / "cameras")
    render_many(rjobs)
    export(ExportRequest(sessions=corpus, repo_id="levr-test/ray", root=d / "ds", fps=10,
                         cameras=sorted((d / "cameras").glob("*.mcap")), merge_group=MERGE_GROUP))
    return d


def _same_tree(a, b) -> list[str]:
    files = sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file())
    assert files == sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file())
    for f in files:
        assert filecmp.cmp(a / f, b / f, shallow=False), f
    return files


def test_retarget_render_and_export_on_three_nodes_give_the_local_bytes(driver, corpus, local, tmp_path):
    nodes = [n for n in ray.nodes() if n["Alive"]]
    assert len(nodes) == 3 and ray.cluster_resources()["CPU"] == 3
    eng = engine(ray=driver.address)
    seen = []
    jobs, total = retarget_plan(corpus, None, tmp_path / "retarget")
    results = retarget_many(jobs, progress=seen.append, engine=eng)
    assert [r.source for r in results] == corpus and sum(seen) == total  # every frame counted once
    assert len(_same_tree(local / "retarget", tmp_path / "retarget")) == SESSIONS

    rjobs, total = render_plan(corpus, VIEWS, tmp_path / "cameras")
    seen.clear()
    render_many(rjobs, progress=seen.append, engine=eng)
    assert sum(seen) == total
    assert len(_same_tree(local / "cameras", tmp_path / "cameras")) == SESSIONS
    eng.close()
    assert ray.is_initialized()  # an engine on someone else's connection leaves it open

    # The same camera files as the local export: export's fingerprint names its inputs by path.
    res = export(ExportRequest(sessions=corpus, repo_id="levr-test/ray", root=tmp_path / "ds", fps=10,
                               cameras=sorted((local / "cameras").glob("*.mcap")), ray=driver.address,
                               merge_group=MERGE_GROUP))
    assert len(res.episodes) == SESSIONS
    files = _same_tree(local / "ds", tmp_path / "ds")
    assert any(f.endswith(".mp4") for f in files) and not (tmp_path / "ds.partial").exists()

    some = [*corpus[:3], *sorted((local / "cameras").glob("*.mcap"))[:3]]
    report(some, tmp_path / "local.html")
    with engine(ray=driver.address) as eng:
        r = report(some, tmp_path / "ray.html", eng)
    assert [name for name, *_ in r.sessions] == [p.name for p in corpus[:3]]
    assert (tmp_path / "ray.html").read_bytes() == (tmp_path / "local.html").read_bytes()


def _render_cli(corpus, out, address) -> subprocess.Popen:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl", "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.Popen([sys.executable, "-m", "levr_log.cli", "render", *map(str, corpus), "--camera", CAMERA_ARG,
                             "--out", str(out), "--ray", address], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_a_task(cluster, raylet: int, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + 300
    while not cluster.running_task(raylet):  # one of levr's tasks is executing on that node
        assert proc.poll() is None, f"the job ended before a task ran there: {proc.stderr.read()[-1500:]}"
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_ctrl_c_cancels_the_tasks_and_publishes_nothing_partial(driver, corpus, local, tmp_path):
    out = tmp_path / "cameras"
    proc = _render_cli(corpus, out, driver.address)
    try:
        _wait_for_a_task(driver, driver.raylet(1), proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err[-2000:]
    deadline = time.monotonic() + 60  # a cancelled task removes its own .partial as it stops
    while any(p.name.endswith(".partial") for p in out.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = sorted(p.name for p in out.iterdir())
    assert len(left) < SESSIONS and all(not n.startswith(".") for n in left), left
    for name in left:  # what was published is whole: a finished task's file, byte for byte
        assert filecmp.cmp(local / "cameras" / name, out / name, shallow=False), name


def test_a_worker_node_killed_mid_job_the_render_completes_with_the_same_bytes(driver, corpus, local, tmp_path):
    out = tmp_path / "cameras"
    proc = _render_cli(corpus, out, driver.address)
    try:
        raylet = driver.raylet(0)
        _wait_for_a_task(driver, raylet, proc)
        os.kill(raylet, signal.SIGKILL)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    assert len(_same_tree(local / "cameras", out)) == SESSIONS  # no .partial left, every output whole


def test_a_cluster_whose_token_this_machine_lacks_is_one_sentence(driver, corpus, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in driver.client_env}
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "retarget", str(corpus[0]), "--out", str(tmp_path),
                        "--ray", driver.address], env={**env, "HOME": str(tmp_path)}, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and "ray get-auth-token" in r.stderr
    assert not list(tmp_path.glob("*.mcap"))
