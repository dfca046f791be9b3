"""Camera sources (video file, OpenCV), their runner, specs, and lossless storage. (Sim cameras are
drawn after the fact from the logged sim state: tests/render.)"""

from __future__ import annotations

import threading

import av
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from levr_log.capture.cameras import (
    PNG,
    RAW,
    CameraRunner,
    OpenCVCameraConfig,
    VideoCameraConfig,
    decode_image,
    image_message,
    parse_camera_spec,
)
from levr_log.capture.recorder import Recorder, stats_counters
from levr_log.errors import UserError
from levr_log.log import SessionReader, topics
from levr_log.render.views import View
from tests.fixtures.sessions import noisy_frame


@settings(max_examples=60, deadline=None)
@given(arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40), st.just(3))), st.sampled_from([PNG, RAW]))
def test_storage_is_lossless(img, codec):
    msg = image_message("cam", img, 123, codec)
    back = decode_image(type(msg).FromString(msg.SerializeToString()))
    assert back.dtype == np.uint8 and np.array_equal(back, img)
    assert msg.timestamp.ToNanoseconds() == 123 and msg.frame_id == "cam"


def test_noisy_frame_sizes_png_vs_raw():
    img = noisy_frame("wrist", 3)
    png = image_message("wrist", img, 0, PNG)
    assert png.format == "png" and len(png.data) < img.nbytes * 0.7, "tuned PNG still compresses noisy frames"
    assert np.array_equal(decode_image(png), img)


def _take(source, n: int, timeout_s: float = 30.0):
    stop = threading.Event()
    out = []
    timer = threading.Timer(timeout_s, stop.set)
    timer.start()
    try:
        for f in source.frames(stop):
            out.append(f)
            if len(out) >= n:
                break
    finally:
        timer.cancel()
    return out


def _write_video(path, frames, fps=15):
    with av.open(str(path), "w") as c:
        s = c.add_stream("ffv1", rate=fps)
        s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "bgr0"
        for f in frames:
            for p in s.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def test_video_file_source_plays_at_the_file_rate(tmp_path):
    frames = [noisy_frame("v", k, h=48, w=64) for k in range(12)]
    path = tmp_path / "clip.mkv"
    _write_video(path, frames, fps=15)
    name, cfg = parse_camera_spec(f"side=file:{path}")
    assert name == "side" and isinstance(cfg, VideoCameraConfig)
    src = cfg.make_source(name)
    src.open()
    got = _take(src, 100)
    assert len(got) == 12, "the source ends with the file"
    assert all(np.array_equal(g.image, f) for g, f in zip(got, frames, strict=True)), "ffv1 is lossless"
    span_s = (got[-1].acquired_mono_ns - got[0].acquired_mono_ns) / 1e9
    assert span_s >= 11 / 15 * 0.9, "paced at 15 fps, not as fast as decoding"
    with pytest.raises(UserError, match="does not exist"):
        VideoCameraConfig(path=str(tmp_path / "nope.mp4")).make_source("x").open()
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    with pytest.raises(UserError, match="cannot read"):
        VideoCameraConfig(path=str(tmp_path / "junk.mp4")).make_source("x").open()


def test_opencv_source_reads_what_opencv_can_open(tmp_path):
    path = tmp_path / "clip.mkv"
    _write_video(path, [noisy_frame("o", k, h=48, w=64) for k in range(5)])
    src = OpenCVCameraConfig(device=str(path)).make_source("usb")
    src.open()
    got = _take(src, 100)
    assert len(got) >= 4 and got[0].image.shape == (48, 64, 3)
    src.close()
    with pytest.raises(UserError, match="cannot open '/dev/video99'"):
        OpenCVCameraConfig(device="/dev/video99").make_source("usb").open()


@pytest.mark.parametrize(("spec", "why"), [
    ("wrist", "NAME=SPEC"), ("wr ist=0", "letters"), ("a=sim:look:1,2>0,0,0", "cannot read"),
    ("a=sim:wrist:30:MJPG", "cannot read"), ("a=file:", "needs a path"), ("a=0@640x480:0", "positive"),
])
def test_bad_camera_specs_are_one_sentence(spec, why):
    with pytest.raises(UserError, match=why):
        parse_camera_spec(spec)


def test_camera_specs():
    assert parse_camera_spec("wrist=/dev/video0@640x480:30")[1] == OpenCVCameraConfig(
        device="/dev/video0", width=640, height=480, fps=30.0)
    assert parse_camera_spec("c=2:60:MJPG")[1] == OpenCVCameraConfig(device=2, fps=60.0, fourcc="MJPG")
    assert parse_camera_spec("top=sim:overhead")[1] == View("top", camera="overhead")
    assert parse_camera_spec("side=sim:look:1,0,1>0,0,0/50@64x48:10")[1] == View(
        "side", eye=(1.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), fovy_deg=50.0, width=64, height=48, fps=10.0)


def test_runner_records_frames_and_calibration(tmp_path):
    clip = tmp_path / "clip.mkv"
    _write_video(clip, [noisy_frame("w", k) for k in range(20)], fps=20)
    path = tmp_path / "s.mcap"
    rec = Recorder(path).start()
    src = VideoCameraConfig(path=str(clip)).make_source("wrist")
    src.open()
    runner = CameraRunner(src, rec.put, rec.clock, PNG)
    rec.add_counters(runner.counters)
    runner.start()
    assert runner.ready.wait(30), "the source starts"
    assert runner.finished.wait(30), "the clip ends"
    runner.stop()
    s = rec.close()
    n = s.written[topics.camera_image("wrist")]
    # A file source keeps the file's clock like a real camera: a frame it fell behind on is dropped
    # and counted (how many depends on the machine's load); every frame is one or the other, and
    # the clock starts at the first frame, so however slow the start that one is kept.
    assert n == s.counters["camera/wrist/frames"] and n + s.counters["camera/wrist/dropped"] == 20 and n > 0
    with SessionReader([path]) as r:
        imgs = list(r.messages([topics.camera_image("wrist")]))
        stats = [stats_counters(m.msg) for m in r.messages([topics.CAPTURE_STATS])]
    first = decode_image(imgs[0].msg)  # losslessly the clip's first frame
    assert first.shape == (240, 320, 3) and np.array_equal(first, noisy_frame("w", 0))
    for m in imgs:  # publish time = acquisition, the image stamp says the same, log time comes after
        assert m.publish_time_ns == m.msg.timestamp.ToNanoseconds() <= m.log_time_ns
    assert stats[-1]["camera/wrist/frames"] == n


@settings(max_examples=200, deadline=None)
@given(
    st.from_regex(r"[A-Za-z0-9_\-]{1,12}", fullmatch=True),
    st.one_of(st.integers(0, 63), st.from_regex(r"/dev/video[0-9]{1,2}", fullmatch=True),
              st.from_regex(r"/dev/v4l/by-path/pci-0000:00:14\.0-usb-0:[1-4]:1\.0-video-index[01]", fullmatch=True)),
    st.one_of(st.none(), st.tuples(st.integers(1, 4096), st.integers(1, 4096))),
    st.one_of(st.none(), st.integers(1, 240)),
    st.one_of(st.none(), st.sampled_from(["MJPG", "YUYV", "H264"])),
)
def test_device_specs_round_trip(name, device, size, fps, fourcc):
    text = f"{name}={device}" + (f"@{size[0]}x{size[1]}" if size else "") + (f":{fps}" if fps else "")
    if fourcc and fps:
        text += f":{fourcc}"
    got_name, cfg = parse_camera_spec(text)
    assert got_name == name and isinstance(cfg, OpenCVCameraConfig)
    assert cfg.device == device
    assert (cfg.width, cfg.height) == (size if size else (None, None))
    assert cfg.fps == (float(fps) if fps else None)
    assert cfg.fourcc == (fourcc if fourcc and fps else None)
