"""Camera view specs: parsing, the canonical text round trip, refusals in one sentence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from levr_log.errors import UserError
from levr_log.render.views import View, look_at_quat, parse_view, parse_views


def test_scene_camera_with_defaults_and_overrides():
    assert parse_view("top=overhead") == View("top", camera="overhead")
    v = parse_view("top=overhead@640x480:15")
    assert (v.camera, v.width, v.height, v.fps) == ("overhead", 640, 480, 15.0)


def test_explicit_pose():
    v = parse_view("side=look:1.2,0.8,0.9>0.4,0,0.2/50@160x120:10")
    assert v.explicit and v.eye == (1.2, 0.8, 0.9) and v.target == (0.4, 0.0, 0.2)
    assert (v.fovy_deg, v.width, v.height, v.fps) == (50.0, 160, 120, 10.0)
    assert parse_view("s=look:1,0,1>0,0,0").fovy_deg == 45.0


@pytest.mark.parametrize("text, words", [
    ("overhead", "NAME=VIEW"),
    ("a b=overhead", "may only use"),
    ("x=look:1,2>0,0,0", "cannot read"),
    ("x=overhead@0x10", "between 1 and"),
    ("x=overhead:0", "frame rate"),
    ("x=look:1,1,1>1,1,1", "the same"),
    ("x=look:1,0,0>0,0,0/200", "field of view"),
])
def test_bad_specs_are_one_sentence(text, words):
    with pytest.raises(UserError) as e:
        parse_view(text)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_duplicate_names_refused():
    with pytest.raises(UserError, match="used twice"):
        parse_views(["a=overhead", "a=wrist"])


_coord = st.floats(-5, 5, allow_nan=False).map(lambda x: round(x, 4))


@given(
    name=st.from_regex(r"[A-Za-z0-9_\-]{1,12}", fullmatch=True),
    scene=st.booleans(),
    eye=st.tuples(_coord, _coord, _coord),
    fovy=st.floats(1, 170).map(lambda x: round(x, 3)),
    w=st.integers(1, 4096), h=st.integers(1, 4096),
    fps=st.sampled_from([1.0, 10.0, 15.0, 29.97, 30.0, 60.0, 1000.0]),
)
def test_spec_round_trips(name, scene, eye, fovy, w, h, fps):
    target = (eye[0] + 1.0, eye[1], eye[2] - 0.5)
    v = (View(name, camera="overhead", width=w, height=h, fps=fps) if scene else
         View(name, eye=eye, target=target, fovy_deg=fovy, width=w, height=h, fps=fps))
    assert parse_view(v.spec()) == v


@given(st.tuples(_coord, _coord, _coord), st.tuples(_coord, _coord, _coord))
def test_look_at_points_the_camera_minus_z_at_the_target(eye, target):
    from scipy.spatial.transform import Rotation

    d = np.subtract(target, eye)
    if np.linalg.norm(d) < 1e-3:
        return
    w, x, y, z = look_at_quat(np.array(eye), np.array(target))
    R = Rotation.from_quat([x, y, z, w]).as_matrix()
    assert np.allclose(-R[:, 2], d / np.linalg.norm(d), atol=1e-9)
    assert abs(R[2, 0]) < 1e-9  # image x stays horizontal (no roll)
