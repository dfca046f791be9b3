"""Hostile files: an MCAP whose records claim gigabytes, YAML with Python tags (embodiment, params,
limits), URDFs with absurd values, attachments named `../…`. Each is one sentence (or, for a
recoverable file, a clean result), in bounded memory, with nothing written outside the output."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from levr_log.embodiment import load_embodiment
from levr_log.errors import UserError
from levr_log.retarget import load_params
from levr_log.robot.limits import load_limits
from tests.embodiment.test_user_embodiment import ARM, HAND, YAML
from tests.fixtures.sessions import build_session

MAX_RSS_MB = 500  # `levr info` and `levr recover` peak at ~60 MB; a claimed gigabyte allocated would exceed this
# `levr ARGS` that, as it exits, writes its own peak RSS (VmHWM: this process image's, from exec on) to
# argv[1]. The rusage of a child is no measure: Linux carries the forking parent's high-water mark across
# fork and exec into the child's ru_maxrss, and pytest here is 1.8 GB by the time this runs.
_PEAK_THEN_LEVR = """
import atexit, re, sys
out = sys.argv.pop(1)
def _peak():
    with open("/proc/self/status") as f:
        kb = re.search(r"VmHWM:\\s+(\\d+)", f.read()).group(1)
    with open(out, "w") as f:
        f.write(kb)
atexit.register(_peak)
sys.argv[0] = "levr"
from levr_log.cli import main
main()
"""


def run_bounded(*args: str, cwd: Path) -> tuple[int, str, str, float]:
    """`levr ARGS`; (exit code, stdout, stderr, peak RSS in MB) of that one process."""
    peak = cwd / ".peak_kb"
    r = subprocess.run([sys.executable, "-c", _PEAK_THEN_LEVR, str(peak), *args], capture_output=True, text=True,
                       cwd=cwd, stdin=subprocess.DEVNULL, timeout=300)
    kb = float(peak.read_text())
    peak.unlink()
    return r.returncode, r.stdout, r.stderr, kb / 1024


def one_sentence(err: str) -> bool:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("levr: ") and "Traceback" not in err


def tree(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def _records(data: bytes):
    """(offset, opcode, length) of each top-level MCAP record."""
    off = 8
    while off + 9 <= len(data):
        op, n = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        yield off, op, n
        if op == 0x0F:  # footer
            return
        off += 9 + n


def test_records_that_claim_gigabytes_are_refused_in_bounded_memory(tmp_path):
    src = build_session(tmp_path / "s.mcap", duration_s=1.0)
    data = bytearray(src.read_bytes())
    chunks = [(o, n) for o, op, n in _records(bytes(data)) if op == 0x06]
    assert chunks
    o, n = chunks[len(chunks) // 2]
    # The chunk's uncompressed size (after start, end: two u64) claims 64 GB; its own length, 1 TB.
    struct.pack_into("<Q", data, o + 9 + 16, 64 << 30)
    claims_64g = tmp_path / "claims_64g.mcap"
    claims_64g.write_bytes(bytes(data))
    struct.pack_into("<Q", data, o + 1, 1 << 40)
    claims_1t = tmp_path / "claims_1t.mcap"
    claims_1t.write_bytes(bytes(data))
    for bad in (claims_64g, claims_1t):
        before = tree(tmp_path)
        rc, out, err, rss = run_bounded("info", str(bad), cwd=tmp_path)
        assert "Traceback" not in err and rss < MAX_RSS_MB, (err, rss)
        assert rc == 0 or one_sentence(err), err
        fixed = tmp_path / f"{bad.stem}_fixed.mcap"
        rc, out, err, rss = run_bounded("recover", str(bad), str(fixed), cwd=tmp_path)
        assert "Traceback" not in err and rss < MAX_RSS_MB, (err, rss)
        assert rc == 0 or one_sentence(err), err
        assert tree(tmp_path) - before <= {fixed, tmp_path / f".{fixed.name}.partial"}  # nothing else written
        if rc == 0:  # every chunk but the lying one kept
            rc, out, err, _ = run_bounded("info", str(fixed), cwd=tmp_path)
            assert rc == 0, err


EVIL = "!!python/object/apply:os.system [\"touch {marker}\"]"


def test_yaml_tags_are_refused_and_never_run(tmp_path):
    marker = tmp_path / "PWNED"
    evil = EVIL.format(marker=marker)
    (tmp_path / "toy_arm.urdf").write_text(ARM)
    (tmp_path / "toy_hand.urdf").write_text(HAND)
    files = {
        "embodiment": (YAML.replace("description: a 6", f"description: {evil}\nx: a 6"), load_embodiment),
        "params": (f"version: 1\narm: {evil}\n", load_params),
        "limits": (f"arm:\n  q_max: {evil}\n", lambda p: load_limits(p, *_default_limits())),
        "top-level tag": (f"--- {evil}\n", load_embodiment),
        "python name": ("!!python/name:os.system\n", load_params),
    }
    for what, (text, load) in files.items():
        p = tmp_path / f"{what.replace(' ', '_')}.yaml"
        p.write_text(text)
        with pytest.raises(UserError) as e:
            load(p)
        assert "\n" not in str(e.value).strip() and p.name in str(e.value), (what, str(e.value))
    assert not marker.exists()
    rc, _, err, _ = run_bounded("embodiments", "check", str(tmp_path / "embodiment.yaml"), cwd=tmp_path)
    assert rc != 0 and one_sentence(err), err
    assert not marker.exists()


def _default_limits():
    from levr_log.robot.backends import make_backend

    return make_backend("sim").limits()


ABSURD = [
    ('lower="-3.0"', 'lower="nan"'),
    ('upper="3.0"', 'upper="1e308"'),
    ('upper="3.0"', 'upper="inf"'),
    ('velocity="2"', 'velocity="-1e300"'),
    ('<parent link="l2"/>', '<parent link="nowhere"/>'),
    ('<origin xyz="0 0 0.3"', '<origin xyz="0 0 1e300"'),
    ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
    ('<mass value="1.0"/>', '<mass value="-5"/>'),
]


@pytest.mark.parametrize("old,new", ABSURD, ids=[n.split()[0][:28] for _, n in ABSURD])
def test_absurd_urdf_values_are_one_sentence_or_sane(tmp_path, old, new):
    arm = ARM.replace(old, new, 1)
    assert arm != ARM
    (tmp_path / "toy_arm.urdf").write_text(arm)
    (tmp_path / "toy_hand.urdf").write_text(HAND)
    (tmp_path / "toy.yaml").write_text(YAML)
    try:
        robot = load_embodiment(tmp_path / "toy.yaml")
    except UserError as e:
        assert "\n" not in str(e).strip(), str(e)
        return
    # Loaded: then whatever it kept is finite and ordered, so no command path sees NaN or inf.
    for lim in (robot.arm_limits, robot.ee_limits):
        for a in (lim.q_min, lim.q_max, lim.v_max):
            assert np.isfinite(a).all(), (new, a)
        assert (lim.q_min <= lim.q_max).all()
        assert (lim.v_max > 0).all()


def test_attachment_names_that_climb_out_write_nothing_outside_out(tmp_path):
    from mcap.writer import Writer

    src = build_session(tmp_path / "in" / "s.mcap", duration_s=1.0)
    # The same session plus attachments whose names try to escape, via levr's own recover path.
    hostile = tmp_path / "in" / "hostile.mcap"
    from levr_log.log import LogFile

    with open(hostile, "wb") as f, LogFile(src) as lf:
        w = Writer(f)
        w.start(profile="levr", library="test")
        for name in ("../../escape.txt", "/tmp/levr_escape_abs.txt", "..\\..\\win.txt", "a/../../b.urdf"):
            w.add_attachment(0, 0, name, "text/plain", b"escaped")
        for k, v in lf.metadata().items():
            w.add_metadata(k, v)
        w.finish()
    out = tmp_path / "out"
    out.mkdir()
    before = tree(tmp_path)
    for args in (["info", str(hostile)], ["recover", str(hostile), str(out / "r.mcap")]):
        rc, _, err, _ = run_bounded(*args, cwd=out)
        assert "Traceback" not in err and (rc == 0 or one_sentence(err)), err
    new = tree(tmp_path) - before
    assert all(out in p.parents for p in new), new
    assert not Path("/tmp/levr_escape_abs.txt").exists()
