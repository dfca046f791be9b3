"""`levr report`: a self-contained, deterministic HTML page whose plots exist and decode."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.viz.conftest import CAMERAS, levr

IMG = re.compile(r'<img alt="([^"]*)" src="data:image/png;base64,([A-Za-z0-9+/=]+)">')
FIGURES = ("tracking", "cameras", "latency", "retarget", "limits")


@pytest.fixture(scope="module")
def page(rich_session: Path, clean_session: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("report") / "report.html"
    proc = levr("report", rich_session, clean_session, "--out", out)
    assert "rich.mcap: 3.0 s" in proc.stdout and "clean.mcap: 2.0 s, keep" in proc.stdout
    return out, out.read_text(encoding="utf-8")


def test_every_plot_exists_and_is_a_real_png(page) -> None:
    _, html = page
    images = IMG.findall(html)
    alts = [a for a, _ in images]
    for key in FIGURES:
        assert f"rich.mcap: {key}" in alts
    for cam in CAMERAS:
        assert f"rich.mcap: camera {cam} thumbnails" in alts
    assert "clean.mcap: camera wrist thumbnails" in alts
    for alt, b64 in images:
        img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[0] > 50 and img.shape[1] > 150, alt
        assert img.std() > 1.0, f"{alt} is blank"
    strip = dict(images)["rich.mcap: camera wrist thumbnails"]
    thumb = cv2.imdecode(np.frombuffer(base64.b64decode(strip), np.uint8), cv2.IMREAD_COLOR)
    assert thumb.shape[1] == 8 * (160 + 2)  # eight 160 px tiles with a 2 px gutter


def test_self_contained_no_external_resources(page) -> None:
    _, html = page
    assert "<script" not in html
    assert not re.search(r'(src|href)="(?!data:|#)', html)


def test_verdict_and_numbers_a_lab_reads(page) -> None:
    _, html = page
    rich = html[html.index('id="s0-rich"'):html.index('id="s1-clean"')]
    clean = html[html.index('id="s1-clean"'):]
    assert "discard" in rich[:300]  # 13.6 % of the session without tracking
    assert re.search(r"right hand dropouts</td><td class=\"num\">1 \(0\.4\d s", rich)
    assert "camera wrist drops</td><td class=\"num\">3 of 90" in rich
    assert "retarget arm holds</td><td class=\"num\">10 of" in rich
    assert "no_ik_solution 10" in rich and "optimizer_failed 10" in rich
    assert "arm recv→sent" in rich and "<td class=num>0.90</td>" in rich
    assert re.search(r"outcome</td><td class=\"num\">SUCCESS", rich) and "the operator judged it: cube in bin" in rich
    assert "keep" in clean[:300]


def test_same_input_same_bytes(rich_session: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a.html", tmp_path / "b.html"
    levr("report", rich_session, "--out", a)
    levr("report", rich_session, "--out", b)
    assert a.read_bytes() == b.read_bytes()


def test_report_bad_input(tmp_path: Path, rich_session: Path) -> None:
    p = levr("report", tmp_path / "missing.mcap", "--out", tmp_path / "r.html", check=False)
    assert p.returncode == 2 and "no such file" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "r.html").exists()
    p = levr("report", rich_session, "--out", tmp_path / "r.pdf", check=False)
    assert p.returncode == 2 and ".html" in p.stderr


def test_session_without_cameras_or_robot(tmp_path: Path) -> None:
    """A hands-only capture still gets a report (missing sections say so) rather than a crash."""
    from tests.fixtures.sessions import build_session

    s = build_session(tmp_path / "hands.mcap", seconds=1.0, arm_state_hz=0, hand_state_hz=0)
    out = tmp_path / "hands.html"
    levr("report", s, "--out", out)
    html = out.read_text()
    assert "hands.mcap: tracking" in html and "No retargeting output" in html and "No per-stage" in html


def test_report_help_has_an_example() -> None:
    assert "Example: levr report" in levr("report", "--help").stdout


def test_raw_image_thumbnails(tmp_path: Path) -> None:
    from tests.fixtures.sessions import build_session

    s = build_session(tmp_path / "raw.mcap", seconds=0.5, cameras=("wrist",), camera_format="rgb8")
    out = tmp_path / "raw.html"
    levr("report", s, "--out", out)
    assert "raw.mcap: camera wrist thumbnails" in dict((a, b) for a, b in IMG.findall(out.read_text()))
