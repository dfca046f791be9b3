"""--workers N equals --workers 1; sessions without retargeting outputs are retargeted on the fly."""

from __future__ import annotations

import filecmp
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from levr_log.export import ExportRequest, export
from levr_log.export.provenance import read_provenance
from levr_log.log import LogFile, topics
from levr_log.retarget import load_params, retarget_session

from .conftest import CAMERAS, levr


@pytest.mark.slow
def test_two_workers_give_the_single_worker_dataset_byte_for_byte(quest_sessions, tmp_path):
    """"Same" is exact here: every session is its own shard whatever the worker count and shards
    merge in input order, so parquet, videos (same packets: LeRobot's merge copies, never
    re-encodes), stats (rewritten with sorted keys) and provenance are identical files."""
    one, two = tmp_path / "one", tmp_path / "two"
    for root, w in ((one, "1"), (two, "2")):
        res = levr("export", *map(str, quest_sessions), "--repo-id", "levr-test/w", "--root", str(root), "--workers", w)
        assert res.returncode == 0, res.stderr
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert any(str(f).endswith(".mp4") for f in files)
    for f in files:
        assert filecmp.cmp(one / f, two / f, shallow=False), f
    stats = json.loads((one / "meta" / "stats.json").read_text())
    frames = sum(e["frames"] for e in read_provenance(one)["episodes"])
    assert stats["observation.images.wrist"]["count"] == [frames * 160 * 120]  # LeRobot counts pixels of every frame, downsampled 2×


@pytest.fixture(scope="module")
def plain_session(build):
    return build("no_retarget", cameras=CAMERAS, seconds=1.5, hands=("right",))


def test_missing_actions_are_retargeted_on_the_fly_with_the_given_parameters(plain_session, tmp_path):
    root = tmp_path / "ds"
    export(ExportRequest(sessions=[plain_session], repo_id="levr-test/rt", root=root, params="xhand_franka"))
    prov = read_provenance(root)
    params = load_params("xhand_franka")
    assert prov["retarget_params"]["hash"] == params.hash
    assert prov["sessions"][0]["derived"][0]["metadata"]["params_hash"] == params.hash

    # The same actions as an independent offline retargeting run, sampled at the ticks.
    derived = tmp_path / "offline.retarget.mcap"
    retarget_session(plain_session, params, derived)
    arm, hand = [], []
    with LogFile(derived) as lf:
        for m in lf.messages([topics.RETARGET_ARM, topics.RETARGET_HAND]):
            (arm if m.topic == topics.RETARGET_ARM else hand).append((m.log_time_ns, list(m.msg.position)))
    e = prov["episodes"][0]
    ticks = e["t0_ns"] + np.round(np.arange(e["frames"]) * (1e9 / 30)).astype(np.int64)
    table = pq.read_table(next((root / "data").rglob("*.parquet")))
    actions = np.stack(table["action"].to_numpy(zero_copy_only=False))
    def path(rows, t):  # the targets' path at t: linear between the bracketing targets, held after the last
        ts = np.array([r[0] for r in rows])
        q = np.array([r[1] for r in rows], float)
        i = int(np.searchsorted(ts, t, side="right")) - 1
        if i + 1 >= len(ts) or ts[i] == t:
            return q[i]
        f = (t - ts[i]) / (ts[i + 1] - ts[i])
        return q[i] + f * (q[i + 1] - q[i])

    for k, t in enumerate(ticks):
        a = np.concatenate([path(arm, t), path(hand, t)])
        np.testing.assert_allclose(actions[k], a.astype(np.float32), atol=2e-6)

    # …and --retargeted with that offline file gives the same rows.
    root2 = tmp_path / "ds2"
    export(ExportRequest(sessions=[plain_session], repo_id="levr-test/rt", root=root2, retargeted=[derived]))
    t2 = pq.read_table(next((root2 / "data").rglob("*.parquet")))
    assert t2.equals(table)
