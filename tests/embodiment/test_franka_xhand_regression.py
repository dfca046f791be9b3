"""franka_xhand as an embodiment retargets exactly as levr did before embodiments existed: the joint
targets (and holds) of deterministic sessions equal, bit for bit, the values recorded from the
pre-embodiment code (tests/fixtures/franka_xhand_golden.json: sha256 of the float64 arrays)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from levr_log.log import LogFile, topics
from levr_log.log.pb import levr_pb2 as pb
from levr_log.retarget import load_params, parse_params, retarget_session
from tests.fixtures.sessions import SessionSpec, build_session

GOLDEN = json.loads((Path(__file__).parents[1] / "fixtures" / "franka_xhand_golden.json").read_text())
EV = pb.SessionEvent
CASES = {
    "orange": SessionSpec(seconds=6.0, motion="orange_cube", hands=("right", "left")),
    "pinch": SessionSpec(seconds=6.0, motion="pinch_cycle", seed=3),
    "clutch": SessionSpec(seconds=5.0, motion="orange_cube", seed=1, extra_events=[
        (1.0, EV.CLUTCH_ENGAGED, "key"), (1.8, EV.CLUTCH_RELEASED, "key"), (3.0, EV.RECENTRE, "")]),
    "legacy": SessionSpec(seconds=4.0, motion="pinch_cycle", pinky_shifted=True, seed=5),
}


def _left():
    text = load_params("xhand_franka").to_yaml().replace("side: right", "side: left")
    return parse_params(text.replace("name: xhand_franka", "name: xhand_franka_left"))


@pytest.mark.parametrize("case", sorted(CASES))
def test_joint_targets_equal_the_pre_embodiment_ones_to_the_bit(case, tmp_path):
    spec = CASES[case]
    session = build_session(tmp_path / f"{case}.mcap", spec)
    sets = [load_params("xhand_franka"), load_params("xhand_franka_smooth")]
    if "left" in spec.hands:
        sets.append(_left())
    for params in sets:
        out = tmp_path / f"{case}_{params.name}.mcap"
        retarget_session(session, params, out)
        with LogFile(out) as lf:
            for topic in (topics.RETARGET_ARM, topics.RETARGET_HAND):
                msgs = [m.msg for m in lf.messages([topic])]
                rows = np.array([list(m.position) + list(getattr(m, "raw_position", [])) + [m.hold] for m in msgs])
                want = GOLDEN[f"{case}/{params.name}{topic}"]
                assert list(msgs[0].names) == want["names"]
                assert list(rows.shape) == want["shape"]
                assert [float.hex(float(v)) for v in rows[min(5, len(rows) - 1)]] == want["first"]
                assert hashlib.sha256(rows.astype(np.float64).tobytes()).hexdigest() == want["sha256"], (case, params.name, topic)
