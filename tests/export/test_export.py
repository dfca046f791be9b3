"""An export of stand-in Quest sessions, checked against the MCAP it came from.

The expected values are computed here by brute force straight from the session files (SessionReader
and plain loops), not with the export's own alignment code.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from levr_log.export import ExportRequest, export
from levr_log.export.provenance import read_provenance
from levr_log.export.validate import ValidationError, decoded_frame_times, validate_dataset
from levr_log.log import SessionReader, topics
from levr_log.models import franka, xhand

from .conftest import CAMERAS

REPO = "levr-test/quest"


@pytest.fixture(scope="module")
def exported(quest_sessions, tmp_path_factory):
    root = tmp_path_factory.mktemp("export") / "ds"
    result = export(ExportRequest(sessions=quest_sessions, repo_id=REPO, root=root))
    return result, root


@pytest.fixture(scope="module")
def dataset(exported):
    _, root = exported
    return LeRobotDataset(REPO, root=root, video_backend="pyav")


class Truth:
    """What a session file says, as plain arrays, read without the export code."""

    def __init__(self, path):
        self.arm_t, self.arm_q, self.arm_dq, self.arm_ee = [], [], [], []
        self.hand_t, self.hand_q, self.hand_eff = [], [], []
        self.act_arm_t, self.act_arm, self.act_hand_t, self.act_hand = [], [], [], []
        self.hand_frames: dict[str, list] = {"left": [], "right": []}
        self.frames: dict[str, list[tuple[int, bytes]]] = {c: [] for c in CAMERAS}
        self.cal = None
        with SessionReader([path]) as r:
            for m in r.messages():
                msg = m.msg if m.topic != topics.ROBOT_DESCRIPTION else None
                if m.topic == topics.ROBOT_ARM_STATE:
                    order = [list(msg.names).index(n) for n in franka.JOINT_NAMES]
                    self.arm_t.append(m.publish_time_ns)
                    self.arm_q.append([msg.position[i] for i in order])
                    self.arm_dq.append([msg.velocity[i] for i in order])
                    self.arm_ee.append(list(msg.ee_pose))
                elif m.topic == topics.ROBOT_HAND_STATE:
                    order = [list(msg.names).index(n) for n in xhand.JOINT_NAMES]
                    self.hand_t.append(m.publish_time_ns)
                    self.hand_q.append([msg.position[i] for i in order])
                    self.hand_eff.append([msg.effort[i] for i in order])
                elif m.topic == topics.RETARGET_ARM:
                    self.act_arm_t.append(m.log_time_ns)
                    self.act_arm.append(list(msg.position))
                elif m.topic == topics.RETARGET_HAND:
                    self.act_hand_t.append(m.log_time_ns)
                    self.act_hand.append(list(msg.position))
                elif m.topic in (topics.VR_LEFT_HAND, topics.VR_RIGHT_HAND):
                    side = "left" if m.topic == topics.VR_LEFT_HAND else "right"
                    w = msg.wrist
                    self.hand_frames[side].append((m.publish_time_ns, (w.x, w.y, w.z), (w.qx, w.qy, w.qz, w.qw)))
                elif topics.camera_name(m.topic) in self.frames and m.topic.endswith("/image"):
                    self.frames[topics.camera_name(m.topic)].append((m.publish_time_ns, msg.data))
                elif m.topic == topics.TF_STATIC:
                    self.cal = msg.transforms[0]

    @staticmethod
    def latest(ts, values, t):
        i = max(k for k, x in enumerate(ts) if x <= t)
        return np.asarray(values[i], np.float64), t - ts[i]

    @staticmethod
    def path(ts, values, t):
        """The targets' path at t: linear between the bracketing targets, the last one held after it."""
        if t >= ts[-1] or t <= ts[0]:
            return Truth.latest(ts, values, t)[0] if t >= ts[0] else np.asarray(values[0], np.float64)
        return Truth.lerp(ts, values, t)

    @staticmethod
    def lerp(ts, values, t):
        hi = next(k for k, x in enumerate(ts) if x >= t)
        if ts[hi] == t:
            return np.asarray(values[hi], np.float64)
        a, b = ts[hi - 1], ts[hi]
        f = (t - a) / (b - a)
        return (1 - f) * np.asarray(values[hi - 1]) + f * np.asarray(values[hi])

    def nearest_frame(self, cam, t) -> int:
        d = [abs(x - t) for x, _ in self.frames[cam]]
        return int(np.argmin(d))

    def frame_rgb(self, cam, k) -> np.ndarray:
        buf = np.frombuffer(self.frames[cam][k][1], np.uint8)
        return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="module")
def truths(quest_sessions):
    return [Truth(p) for p in quest_sessions]


def _ticks(prov, ep):
    e = prov["episodes"][ep]
    return e["t0_ns"] + np.round(np.arange(e["frames"]) * (1e9 / prov["fps"])).astype(np.int64)


def _rows(dataset):
    return dataset.hf_dataset.with_format("numpy")


def test_loads_with_pyav_and_holds_every_planned_frame(exported, dataset):
    result, root = exported
    assert dataset.num_episodes == 2 == len(result.episodes)
    assert len(dataset) == result.frames == sum(e.frames for e in result.episodes)
    assert all(e.frames >= 57 for e in result.episodes)  # 2 s sessions at 30 Hz, trimmed by < 0.1 s
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 30 and info["robot_type"] == "franka_fer_xhand"
    assert {f"observation.images.{c}" for c in CAMERAS} <= set(info["features"])
    item = dataset[len(dataset) - 1]
    assert tuple(item["observation.images.wrist"].shape) == (3, 240, 320)


def test_every_row_action_and_state_equal_the_session_at_its_tick(exported, dataset, truths):
    _, root = exported
    prov = read_provenance(root)
    rows = _rows(dataset)
    start = 0
    for ep, truth in enumerate(truths):
        ticks = _ticks(prov, ep)
        for k, t in enumerate(ticks):
            row = rows[start + k]
            q, age = truth.latest(truth.arm_t, truth.arm_q, t)
            assert age <= 10_000_000
            dq, _ = truth.latest(truth.arm_t, truth.arm_dq, t)
            ee, _ = truth.latest(truth.arm_t, truth.arm_ee, t)
            hq = truth.lerp(truth.hand_t, truth.hand_q, t)
            he = truth.lerp(truth.hand_t, truth.hand_eff, t)
            a_arm = truth.path(truth.act_arm_t, truth.act_arm, t)
            a_hand = truth.path(truth.act_hand_t, truth.act_hand, t)
            np.testing.assert_allclose(row["action"], np.concatenate([a_arm, a_hand]).astype(np.float32), atol=2e-6)
            np.testing.assert_array_equal(row["observation.state"],
                                          np.concatenate([q, dq, ee, hq, he]).astype(np.float32))
            assert row["frame_index"] == k and row["episode_index"] == ep
            assert row["timestamp"] == np.float32(k / 30)
        start += len(ticks)


def test_operator_features_and_tracking_validity(exported, dataset, truths):
    from scipy.spatial.transform import Rotation

    _, root = exported
    prov = read_provenance(root)
    rows = _rows(dataset)
    M = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    start = 0
    for ep, truth in enumerate(truths):
        c = truth.cal
        R_cal = Rotation.from_quat([c.rotation.x, c.rotation.y, c.rotation.z, c.rotation.w]).as_matrix()
        t_cal = np.array([c.translation.x, c.translation.y, c.translation.z])
        ticks = _ticks(prov, ep)
        for k in range(0, len(ticks), 7):
            row = rows[start + k]
            frames = truth.hand_frames["right"]
            i = max(j for j, f in enumerate(frames) if f[0] <= ticks[k])
            _, p, q = frames[i]
            np.testing.assert_allclose(row["operator.right.wrist_pose"][:3], R_cal @ M @ np.asarray(p) + t_cal, atol=1e-5)
            R = R_cal @ M @ Rotation.from_quat(q).as_matrix() @ M.T
            got = Rotation.from_quat(row["operator.right.wrist_pose"][3:]).as_matrix()
            np.testing.assert_allclose(got, R, atol=1e-5)
            assert float(row["operator.right.tracking_valid"]) == 1.0
            # session a streams no left hand: flagged invalid on every row, never made up
            assert float(row["operator.left.tracking_valid"]) == (1.0 if truth.hand_frames["left"] else 0.0)
        start += len(ticks)


def test_decoded_video_matches_the_lossless_frames_within_codec_error(exported, dataset, truths):
    """h264 (crf 23, yuv420p) on noisy 320×240 frames: measured PSNR ≈ 36 dB against the PNGs, and
    every decoded frame is nearer its own source frame than the neighbours (no frame shifted)."""
    _, root = exported
    prov = read_provenance(root)
    psnrs, maes = [], []
    start = 0
    for ep, truth in enumerate(truths):
        ticks = _ticks(prov, ep)
        for k in range(0, len(ticks), 5):
            item = dataset[start + k]
            for cam in CAMERAS:
                got = (item[f"observation.images.{cam}"].numpy().transpose(1, 2, 0) * 255).round().astype(np.int16)
                j = truth.nearest_frame(cam, ticks[k])
                assert abs(truth.frames[cam][j][0] - ticks[k]) <= 20_000_000
                ref = truth.frame_rgb(cam, j).astype(np.int16)
                err = np.abs(got - ref)
                maes.append(err.mean())
                psnrs.append(10 * np.log10(255**2 / np.mean(err.astype(np.float64) ** 2)))
                # Which frame is it? The moving orange square (rows 100–140) tells, once the
                # sensor noise is blurred away: the own frame must fit better than either neighbour.
                own = _square_error(got, ref, j)
                for jj in (j - 1, j + 1):
                    if 0 <= jj < len(truth.frames[cam]):
                        assert _square_error(got, truth.frame_rgb(cam, jj).astype(np.int16), j) > 2 * own
        start += len(ticks)
    print(f"video vs lossless: PSNR min {min(psnrs):.1f} dB, median {np.median(psnrs):.1f} dB; "
          f"mean abs error max {max(maes):.2f}, median {np.median(maes):.2f} (0–255)")
    assert min(psnrs) > 30.0
    assert max(maes) < 4.0


def _square_error(a: np.ndarray, b: np.ndarray, k: int) -> float:
    """Blurred difference around where frame k draws its square (tests/fixtures/sessions.noisy_frame)."""
    x = (k * 3) % (320 - 40)
    win = (slice(95, 145), slice(max(0, x - 8), x + 48))
    blur = [cv2.GaussianBlur(im[win].astype(np.float32), (0, 0), 1.5) for im in (a, b)]
    return float(np.abs(blur[0] - blur[1]).mean())


def test_provenance_names_sources_parameters_and_alignment(exported, quest_sessions):
    from levr_log.log.metadata import file_sha256

    _, root = exported
    prov = read_provenance(root)
    assert [s["file"] for s in prov["sessions"]] == [p.name for p in quest_sessions]
    assert [s["sha256"] for s in prov["sessions"]] == [file_sha256(p) for p in quest_sessions]
    assert prov["preset"] == "levr" and prov["fps"] == 30 and prov["levr_version"]
    assert prov["actions"]["topics"] == ["/retarget/arm", "/retarget/hand"]
    assert prov["rules"]["camera_tolerance_ms"] == 20.0
    feats = {f["feature"]: f for f in prov["episodes"][0]["features"]}
    assert feats["camera third_person"]["worst_ms"] == pytest.approx(7.0, abs=0.01)  # its clock offset
    assert feats["camera wrist"]["worst_ms"] == pytest.approx(11.0, abs=0.01)
    assert all(f["bad_ticks"] == 0 for f in feats.values() if f["required"])
    assert prov["refused"] == []


def test_validation_catches_a_video_with_missing_frames(exported, tmp_path):
    """The safety net for LeRobot's streaming encoder dropping frames: a video cut short is caught."""
    import shutil

    import av

    result, root = exported
    copy = tmp_path / "ds"
    shutil.copytree(root, copy)
    video = next((copy / "videos" / "observation.images.wrist").rglob("*.mp4"))
    n = decoded_frame_times(video).size
    # Re-mux without the last 5 packets (no re-encode), as a drop at the end would leave it.
    with av.open(str(video)) as src, av.open(str(video.with_suffix(".cut.mp4")), "w") as dst:
        s = src.streams.video[0]
        o = dst.add_stream_from_template(s)
        packets = [p for p in src.demux(s) if p.dts is not None]
        for p in packets[:-5]:
            p.stream = o
            dst.mux(p)
    video.with_suffix(".cut.mp4").replace(video)
    assert decoded_frame_times(video).size == n - 5
    with pytest.raises(ValidationError, match="camera observation.images.wrist has .* video frames but .* rows"):
        validate_dataset(copy, REPO, [e.frames for e in result.episodes])


def test_a_session_without_cameras_exports_state_and_actions(build, tmp_path):
    s = build("no_cameras", retarget=True, seconds=1.0)
    result = export(ExportRequest(sessions=[s], repo_id="levr-test/nocam", root=tmp_path / "ds"))
    ds = LeRobotDataset("levr-test/nocam", root=tmp_path / "ds", video_backend="pyav")
    assert len(ds) == result.frames >= 29 and not ds.meta.video_keys
    assert tuple(ds[0]["action"].shape) == (19,)
