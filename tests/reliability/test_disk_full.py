"""A full disk (ENOSPC) or a file size limit (EFBIG from RLIMIT_FSIZE, SIGXFSZ ignored) during capture,
teleop, retarget and export: one sentence and a non-zero exit, what was written before it recoverable,
and nothing published under a final name that is not complete.

ENOSPC is injected in the file layer of the real `levr` process (enospc/sitecustomize.py: Python's
`open` under one directory shares a byte budget); EFBIG is the kernel's own, for every write of the
process and its children (LeRobot's parquet and video writers too).
"""

from __future__ import annotations

import resource
import signal
import subprocess
from pathlib import Path

import pytest

from levr_log.log import SessionReader, topics
from levr_log.log.recover import recover
from tests.fixtures.sessions import build_session
from tests.reliability.crash_campaign import ENV, LEVR, free_port, popen, stop, wait_port

ENOSPC_DIR = Path(__file__).parent / "enospc"
MESSAGES = {"enospc": "No space left on device", "efbig": "File too large"}


def _run(args: list[str], fault: str, budget: int, where: Path, feed_port: int | None = None,
         timeout: float = 180) -> subprocess.CompletedProcess:
    env, pre = dict(ENV), None
    if fault == "enospc":
        env.update(PYTHONPATH=str(ENOSPC_DIR), LEVR_FAULT_ENOSPC_DIR=str(where), LEVR_FAULT_ENOSPC_BYTES=str(budget))
    else:
        def pre() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (budget, budget))
    p = subprocess.Popen([*LEVR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=pre, stdin=subprocess.DEVNULL)
    quest = None
    if feed_port is not None and wait_port(feed_port, p):
        quest = popen("sim-quest", "--duration", "120", "--port", str(feed_port))
    try:
        out, err = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
        if quest is not None:
            stop(quest)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def _one_sentence(r: subprocess.CompletedProcess, fault: str, *fragments: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("levr: "), r.stderr[-3000:]
    for f in (MESSAGES[fault], *fragments):
        assert f in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def robot() -> str:
    port = free_port()
    p = popen("serve-robot", "--backend", "sim", "--port", str(port))
    try:
        assert wait_port(port, p), "levr serve-robot did not start"
        yield f"127.0.0.1:{port}"
    finally:
        stop(p)


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    return build_session(tmp_path_factory.mktemp("df") / "s.mcap", seconds=1.0, cameras=("wrist",), retarget=True)


# capture and teleop record through the same SessionWriter, so its EFBIG is tried once (under capture);
# teleop's own stop path (robot, retargeting worker) is tried with ENOSPC.
@pytest.mark.parametrize(("command", "fault"), [("capture", "enospc"), ("capture", "efbig"), ("teleop", "enospc")])
def test_live_recording_stops_cleanly_and_keeps_what_it_wrote(command, fault, robot, tmp_path):
    out = tmp_path / "s.mcap"
    port = free_port()
    args = ["--out", str(out), "--robot", robot, "--tcp-port", str(port)]
    args += ["--udp-port", "0"] if command == "capture" else ["--udp-port", "-1", "--no-key-clutch"]
    # ~130 kB: the header and attachments (~80 kB), then under a second of the 1 kHz robot state.
    r = _run([command, *args], fault, 130_000, tmp_path, feed_port=port)
    line = _one_sentence(r, fault, "the recording stopped early", "levr recover")
    assert str(out) in line
    fixed = tmp_path / "fixed.mcap"
    rep = recover(out, fixed)
    assert rep.chunks_damaged == 0 and rep.messages > 0
    assert rep.per_topic[topics.ROBOT_ARM_STATE] > 0 and rep.metadata >= 1 and rep.attachments >= 1
    with SessionReader([fixed]) as rd:  # everything that reached the disk reads back
        assert sum(1 for _ in rd.messages()) == rep.messages
    assert rep.bytes_in <= 130_000


@pytest.mark.parametrize("fault", ["enospc", "efbig"])
def test_retarget_publishes_nothing_on_a_full_disk(fault, session, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    r = _run(["retarget", str(session), "--out", str(out)], fault, 20_000, out)
    _one_sentence(r, fault, "cannot write", "s.retarget.mcap")
    assert list(out.iterdir()) == [], "no output and no .partial left behind"


@pytest.mark.parametrize(("fault", "budget"), [("enospc", 3_000), ("efbig", 60_000)])
def test_export_publishes_no_partial_dataset_on_a_full_disk(fault, budget, session, tmp_path):
    root = tmp_path / "ds"
    r = _run(["export", str(session), "--repo-id", "local/df", "--root", str(root)], fault, budget, tmp_path)
    _one_sentence(r, fault, "writing the dataset failed", f"nothing was published at {root}")
    assert not root.exists()
    partial = root.with_name("ds.partial")
    if partial.exists():  # only with finished sessions to resume from, and never loadable as a dataset
        assert (partial / "INCOMPLETE").exists() and not (partial / "meta" / "info.json").exists()
