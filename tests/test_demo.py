"""`levr demo` runs to the end, and every artefact it names exists and opens with its own reader."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import av
import numpy as np
import pytest

pytestmark = pytest.mark.slow


def test_demo_runs_and_every_artefact_opens(tmp_path):
    out = tmp_path / "demo"
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    res = subprocess.run([sys.executable, "-m", "levr_log.cli", "demo", "--out", str(out)], capture_output=True,
                         text=True, env=env, timeout=900, stdin=subprocess.DEVNULL)
    assert res.returncode == 0, (res.stdout + res.stderr)[-4000:]
    named = re.findall(r"^  (/\S+)$", res.stdout, flags=re.M)
    assert len(named) == 8, res.stdout[-2000:]
    assert "refused, not padded" not in res.stdout and "recording it again" not in res.stdout
    for p in named:
        assert os.path.exists(p), p

    from levr_log.log import LogFile, SessionReader, topics

    session = out / "session.mcap"
    with LogFile(session) as lf:
        counts = {c.topic: c.count for c in lf.channels}
    # In lockstep every tracking frame is retargeted and sent, and the scene judged the pick.
    hands, arm = counts[topics.VR_RIGHT_HAND], counts[topics.RETARGET_ARM]
    assert hands > 500 and arm == hands == counts[topics.ROBOT_ARM_COMMAND], counts
    assert "the simulation judged the attempt: SUCCESS" in res.stdout
    # The sim's state at every tick.
    assert counts[topics.SIM_STATE] > 1000 and not any(t.startswith("/camera/") for t in counts)
    with SessionReader([session]) as r:
        sim_ns = [m.msg.sim_time_ns for m in r.messages([topics.SIM_STATE])]
    span_s = (sim_ns[-1] - sim_ns[0]) / 1e9
    with LogFile(out / "session.cameras.mcap") as lf:
        frames = {c.topic: c.count for c in lf.channels}
    n = {frames[topics.camera_image(c)] for c in ("overhead", "third_person", "wrist")}
    assert len(n) == 1 and abs(n.pop() - 30 * span_s) <= 1  # one frame per 1/30 s of sim time, the same for every view
    assert counts[topics.ROBOT_ARM_COMMAND] > 100
    derived = sorted((out / "retargeted").glob("*.mcap"))
    assert len(derived) == 2
    with SessionReader(derived) as r:
        assert r.has_topic(topics.RETARGET_HAND)

    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("local/levr_demo", root=out / "dataset", video_backend="pyav")
    assert ds.meta.total_episodes == 1 and len(ds) > 100
    # The action is what the robot does: the arm is where action[t] said one frame later, to the last frame.
    names_a, names_s = ds.meta.features["action"]["names"], ds.meta.features["observation.state"]["names"]
    arm = [names_s.index(n) for n in names_a[:7]]
    act = np.stack([np.asarray(a) for a in ds.hf_dataset["action"]])[:, :7]
    state = np.stack([np.asarray(x) for x in ds.hf_dataset["observation.state"]])[:, arm]
    assert np.abs(act[:-1] - state[1:]).max() < 0.05
    from levr_log.export.provenance import read_provenance

    features = read_provenance(out / "dataset")["episodes"][0]["features"]
    cams = [f for f in features if f["feature"].startswith("camera ")]
    assert len(cams) == 3 and all(f["bad_ticks"] == f["filled_ticks"] == 0 for f in cams), cams
    assert np.isfinite(ds[len(ds) - 1]["action"].numpy()).all()

    with av.open(str(out / "replay.mp4")) as f:
        frames = sum(1 for _ in f.decode(video=0))
    assert frames > 100

    from rerun.chunk import RrdReader

    entities = {chunk.entity_path for chunk in RrdReader(out / "session.rrd").stream()}
    assert any("camera" in e for e in entities) and any("hand" in e for e in entities), sorted(entities)[:20]
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 5
