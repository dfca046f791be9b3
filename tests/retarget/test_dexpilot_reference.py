"""levr's DexPilot against dex-retargeting 0.5's own, on each built-in hand's URDF and references
(the XHand's five fingers, the Allegro's four; tests/fixtures/references.py adapts the URDF to F).

- the numpy objective has dex-retargeting's value (plus the λ term dex leaves out of its value)
  and exactly its gradient, with the same pinch state machine;
- on the same frames from the same warm start, levr's solution is never worse in objective and
  lands where dex-retargeting's does.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from levr_log.capture.sim_quest.motion import orange_cube, pinch_cycle
from levr_log.embodiment import load_embodiment
from levr_log.retarget.ee.hand import hand
from levr_log.retarget.ee.hand.dexpilot import AdaptiveReferences
from levr_log.retarget.ee.hand.hand import HandBranch
from levr_log.retarget.params import HandParams
from tests.fixtures.references import DexReference

P = HandParams()
HANDS = ["franka_xhand", "ur5_allegro"]


@functools.cache
def _robot(name):
    return load_embodiment(name)


def _branch(name) -> HandBranch:
    return HandBranch(P, "right", _robot(name))


def _human_vectors(b: HandBranch, n: int, step: int) -> list[np.ndarray]:
    out = []
    for motion in (pinch_cycle(), orange_cube()):
        for i in range(0, n * step, step):
            P_mano = hand.preprocess(motion.frame(i / 70).landmarks, side="right", scale=b._scale,
                                     wrist_frame=P.wrist_frame, pinky=None)
            # dex-retargeting computes in float32: give both sides float32-exact inputs
            out.append(hand.human_vectors(P_mano, b.human_origin, b.human_task).astype(np.float32).astype(np.float64))
    return out


def _f32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float32).astype(np.float64)


@pytest.mark.parametrize("name", HANDS)
def test_value_and_gradient_equal_dex_retargeting(name):
    b = _branch(name)
    model, solver = b.model, b.solver
    dex = DexReference(_robot(name), b, P)
    refs = AdaptiveReferences(P, solver.vs)
    rng = np.random.default_rng(7)
    projected_seen = 0
    for v in _human_vectors(b, 60, 7):
        q_prev = _f32(model.lower + (model.upper - model.lower) * rng.random(model.nq))
        f_dex = dex.objective(v, q_prev)
        ref, w = refs.update(v)
        assert np.array_equal(refs.projected, dex.projected)  # same pinch state machine
        projected_seen += int(refs.projected.any())
        for _ in range(3):
            q = model.lower + (model.upper - model.lower) * rng.random(model.nq)
            g_dex, g = np.zeros(model.nq), np.zeros(model.nq)
            value_dex = f_dex(q.copy(), g_dex)
            value = solver.objective.evaluate(q, ref, w, q_prev, g)
            lam_term = P.regularization * float((q - q_prev) @ (q - q_prev))
            assert value - lam_term == pytest.approx(value_dex, abs=1e-9, rel=1e-9)
            assert np.allclose(g, g_dex, rtol=1e-9, atol=1e-9)
    assert projected_seen > 10  # the pinch (projected) branch of the references was exercised


@pytest.mark.parametrize("name", HANDS)
def test_never_worse_than_dex_retargeting_on_the_same_frames(name):
    b = _branch(name)
    model, solver = b.model, b.solver
    dex = DexReference(_robot(name), b, P)
    q_warm = 0.5 * (model.lower + model.upper)
    worse, tip_gap = [], []
    for v in _human_vectors(b, 150, 3):
        q_warm = np.clip(q_warm, model.lower, model.upper)
        q_dex = np.clip(dex.solve(v, q_warm), model.lower, model.upper)
        solver.q_prev = q_warm.copy()
        res = solver.solve(v)
        assert res.ok
        ref, w = solver.objective._ref, solver.objective._w * solver.vs.n_vectors
        f = lambda q, ref=ref, w=w, q0=q_warm: solver.objective.evaluate(q, ref, w, q0)  # noqa: E731
        worse.append(f(res.q) - f(q_dex))
        tip_gap.append(np.linalg.norm(model.tips(res.q) - model.tips(q_dex), axis=1).max())
        q_warm = q_dex  # both continue from the reference's solution
    worse = np.array(worse)
    assert worse.max() <= 1e-6, f"levr worse than dex-retargeting by {worse.max():.3g} on some frame"
    assert worse.mean() <= 0.0
    # same local optimum: fingertips where dex-retargeting puts them
    assert np.median(tip_gap) < 1e-3 and np.max(tip_gap) < 0.01
