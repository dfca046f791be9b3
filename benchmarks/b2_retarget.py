"""B2 — offline retarget: frames/s per core, arm + hand, on the reference 60 s session.

The workload (BENCHMARKS.md): 2 hands at 70 Hz, 3 cameras 320×240 at 30 fps, arm state at 1 kHz,
hand state at 100 Hz; the right hand drives the robot (4200 tracking frames).

- levr: `RetargetPipeline.step` over the session's decoded `/vr/*` and `/session/events`
  messages, producing the `/retarget/*` messages (differential intent + GeoFIK with the
  near-previous q7 search; numpy DexPilot objective + SLSQP from two Gauss–Newton steps).
- reference: the reference pipeline on the same decoded messages — the same frame maths, GeoFIK
  with a bounded Brent q7 search over the whole q7 range (scipy, xatol 1e-6, ≤ 100 iterations,
  maximising the same J over the solutions at each q7), and dex-retargeting 0.5's DexPilot
  (`RetargetingConfig.from_dict(XHand config).build()`, its own low-pass at α = 0.6).

Runs alternate (levr, reference) per pair, each from a fresh state; frames/s per core = frames ÷
process CPU seconds (wall beside it). Quality on the same frames: the hand objective per frame from a
common warm start (levr − reference: must never be worse), the fingertip-vector error of the
commanded hand, and the arm's redundancy score J, IK failures and FK-verified pose error.
One JSON line per result; the ratio (median over pairs) is printed last.

    python benchmarks/b2_retarget.py            # 60 s session, 3 pairs
    python benchmarks/b2_retarget.py --quick    # 5 s session without cameras, 1 pair (CI smoke)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import geofikpy  # noqa: E402
from dex_retargeting.retargeting_config import RetargetingConfig  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402

from benchmarks._common import emitter  # noqa: E402
from levr_log.log import SessionReader, topics  # noqa: E402
from levr_log.log.pb import levr_pb2 as pb  # noqa: E402
from levr_log.models import paths, xhand  # noqa: E402
from levr_log.retarget import RetargetPipeline, load_params, retarget_session  # noqa: E402
from levr_log.retarget import hand as H  # noqa: E402
from levr_log.retarget.arm import Q_MAX, Q_MIN, ArmIK  # noqa: E402
from levr_log.retarget.dexpilot import DexPilotSolver  # noqa: E402
from levr_log.retarget.frames import Anchor, intent_target, matrix_to_quat, pose_matrix, quat_to_matrix  # noqa: E402
from levr_log.retarget.xhand_model import XHandModel  # noqa: E402
from tests.fixtures.sessions import build_session  # noqa: E402

CAMERAS = ("overhead", "third_person", "wrist")


emit = emitter("b2_retarget")


@contextlib.contextmanager
def quiet_stdout():
    """GeoFIK prints "unable to assembly kinematic chain" to fd 1 for unreachable q7 values; the
    reference's full-range search hits many. Keep them out of the JSON lines."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


# -- the reference pipeline -----------------------------------------------------------------------------
class Reference:
    """What the reference does per frame, on levr's frame maths and human-vector preprocessing."""

    def __init__(self, params, model: XHandModel) -> None:
        self.p = params
        self.arm = ArmIK(params.arm)  # only for the tool frame and FK: its search is not used here
        self.model = model
        cfg = {
            "type": "DexPilot",
            "urdf_path": str(paths.model_path("xhand_right.urdf")),
            "wrist_link_name": xhand.BASE_LINK,
            "finger_tip_link_names": list(xhand.FINGERTIP_LINKS),
            "target_joint_names": list(model.joint_names),
            "scaling_factor": 1.0,  # levr scales the landmarks (hand.scale) before the vectors
            "low_pass_alpha": params.hand.filter_alpha,
            "project_dist": params.hand.project_dist_m,
            "escape_dist": params.hand.escape_dist_m,
        }
        self.dex = RetargetingConfig.from_dict(cfg).build()
        ranges = Q_MAX - Q_MIN
        a = params.arm
        self._wn, self._wc = np.asarray(a.neutral_joint_weights) / ranges, np.asarray(a.continuity_joint_weights) / ranges
        self._w = (a.weights.manipulability, a.weights.neutral, a.weights.continuity)
        self._q_neutral = np.asarray(a.neutral_rad)
        self.anchor = None
        self.q_arm = np.asarray(a.home_rad, dtype=float).copy()

    def _score(self, r, R, q7, q_prev):
        J, sols, n = geofikpy.franka_J_ik_q7(r, R, q7, True)
        if n == 0:
            return -1e9, None
        sols, J = np.asarray(sols)[:n], np.asarray(J)[:n]
        ok = ~np.isnan(sols).any(axis=1)
        if not ok.any():
            return -1e9, None
        sols, J = sols[ok], J[ok]
        manip = np.sqrt(np.clip(np.linalg.det(J.transpose(0, 2, 1) @ J), 0, None))
        wm, wn, wc = self._w
        s = (wm * manip - wn * np.linalg.norm((sols - self._q_neutral) * self._wn, axis=1)
             - wc * np.linalg.norm((sols - q_prev) * self._wc, axis=1))
        k = int(np.argmax(s))
        return float(s[k]), sols[k]

    def step(self, msg: pb.HandTracking):
        w = msg.wrist
        p_vr = np.array([w.x, w.y, w.z])
        q_vr = np.array([w.qx, w.qy, w.qz, w.qw])
        q_vr /= np.linalg.norm(q_vr)
        if self.anchor is None:
            T = self.arm.fk_tool(self.q_arm)
            self.anchor = Anchor(p_vr, q_vr, T[:3, 3].copy(), matrix_to_quat(T[:3, :3]))
        a = self.p.arm
        t = intent_target(self.anchor, p_vr, q_vr, a.M, a.scale, a.max_displacement_m)
        T_E = pose_matrix(t.p_tool_base, quat_to_matrix(t.q_tool_base)) @ self.arm.T_tool_E
        r, R = T_E[:3, 3].tolist(), T_E[:3, :3].ravel().tolist()
        res = minimize_scalar(lambda q7: -self._score(r, R, q7, self.q_arm)[0], bounds=(Q_MIN[6], Q_MAX[6]),
                              method="bounded", options={"xatol": 1e-6, "maxiter": 100})
        score, q = self._score(r, R, float(res.x), self.q_arm)
        if q is not None:
            self.q_arm = q
        h = self.p.hand
        P = H.preprocess(np.array(msg.landmarks).reshape(21, 3), side="right", scale=h.scale,
                         wrist_frame=h.wrist_frame, pinky=None)
        q_hand = self.dex.retarget(H.human_vectors(P))  # dex's joint order = model.joint_names
        return self.q_arm.copy(), q is not None, score, q_hand, T_E


def load_frames(session: Path):
    wanted = [topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND, topics.SESSION_EVENTS]
    with SessionReader([session]) as r:
        return [(m.topic, m.msg, m.log_time_ns) for m in r.messages(wanted)]


def run_levr(params, msgs, model):
    pipe = RetargetPipeline(params, hand_model=model)
    out = []
    wall, cpu = time.perf_counter(), time.process_time()
    for topic, msg, t in msgs:
        res = pipe.step(topic, msg, t)
        if res:
            out.append((res[0][1], res[1][1]))
    return time.perf_counter() - wall, time.process_time() - cpu, out


def run_reference(params, msgs, model):
    ref = Reference(params, model)
    frames = [m for topic, m, _ in msgs if topic == topics.VR_RIGHT_HAND]
    out = []
    with quiet_stdout():
        wall, cpu = time.perf_counter(), time.process_time()
        for msg in frames:
            out.append(ref.step(msg))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return wall, cpu, out


def fingertip_error_mm(model: XHandModel, params, msgs, q_levr_order: np.ndarray) -> float:
    """Mean over frames and the 15 vectors of ‖v_robot(q) − v_human‖ (levr's metric), mm."""
    from levr_log.retarget.dexpilot import DexPilotObjective

    obj = DexPilotObjective(model, params.hand.huber_delta_m, params.hand.regularization)
    frames = [m for topic, m, _ in msgs if topic == topics.VR_RIGHT_HAND]
    errs = []
    for msg, q in zip(frames, q_levr_order, strict=True):
        P = H.preprocess(np.array(msg.landmarks).reshape(21, 3), side="right", scale=params.hand.scale,
                         wrist_frame=params.hand.wrist_frame, pinky=None)
        V = obj.robot_vectors(q[model.from_levr])
        errs.append(np.linalg.norm(V - H.human_vectors(P), axis=1).mean())
    return float(np.mean(errs)) * 1e3


def hand_objective_same_frames(params, msgs, model, every: int):
    """Per frame, from the reference's previous solution as a common warm start, both solvers on the
    same references: levr's objective minus the reference's (the full objective, λ term included)."""
    ref = Reference(params, model)
    opt = ref.dex.optimizer
    # Compare on one box: dex-retargeting widens the URDF limits by 1e-3 rad, levr does not.
    opt.set_joint_limit(np.stack([model.lower, model.upper], axis=1), epsilon=0.0)
    solver = DexPilotSolver(model, params.hand)
    q_warm = 0.5 * (model.lower + model.upper)
    diffs, diffs_vec = [], []
    frames = [m for topic, m, _ in msgs if topic == topics.VR_RIGHT_HAND]
    for i, msg in enumerate(frames):
        P = H.preprocess(np.array(msg.landmarks).reshape(21, 3), side="right", scale=params.hand.scale,
                         wrist_frame=params.hand.wrist_frame, pinky=None)
        v = H.human_vectors(P).astype(np.float32).astype(np.float64)
        q_warm = np.clip(q_warm, model.lower, model.upper)
        q_dex = np.clip(opt.retarget(v, np.array([]), q_warm).astype(np.float64), model.lower, model.upper)
        solver.q_prev = q_warm.copy()
        res = solver.solve(v)  # keeps the pinch state in step with dex-retargeting's
        if i % every == 0:
            o = solver.objective
            ref_v, w = o._ref.copy(), o._w * 15

            def f(q, r=ref_v, w=w, q0=q_warm, o=o):
                return o.evaluate(q, r, w, q0)

            diffs.append(f(res.q) - f(q_dex))
            diffs_vec.append(o.vector_cost(o.robot_vectors(res.q), ref_v, w) - o.vector_cost(o.robot_vectors(q_dex), ref_v, w))
        q_warm = q_dex
    return np.array(diffs), np.array(diffs_vec)


def arm_score_same_frames(params, model, lout):
    """Per frame, the reference's full-range Brent on levr's target and from levr's previous joint
    vector (so both score J with the same q_prev): levr's J minus the reference's, and failures."""
    ref = Reference(params, model)
    q_prev = np.asarray(params.arm.home_rad, dtype=float)
    diffs, ref_fail = [], 0
    with quiet_stdout():
        for arm, _ in lout:
            if arm.hold != pb.HOLD_NONE:
                continue
            T_E = pose_matrix(np.array(arm.target_position), quat_to_matrix(np.array(arm.target_quaternion))) \
                @ ref.arm.T_tool_E
            r, R = T_E[:3, 3].tolist(), T_E[:3, :3].ravel().tolist()
            res = minimize_scalar(lambda q7, r=r, R=R, qp=q_prev: -ref._score(r, R, q7, qp)[0], bounds=(Q_MIN[6], Q_MAX[6]),
                                  method="bounded", options={"xatol": 1e-6, "maxiter": 100})
            score, q = ref._score(r, R, float(res.x), q_prev)
            if q is None:
                ref_fail += 1
            else:
                diffs.append(arm.objective - score)
            q_prev = np.array(arm.position)
    return np.array(diffs), ref_fail


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s session without cameras, 1 pair (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--pairs", type=int, default=None)
    args = ap.parse_args()
    seconds = args.seconds or (5.0 if args.quick else 60.0)
    pairs = args.pairs or (1 if args.quick else 3)
    params = load_params("xhand_franka")
    model = XHandModel()
    with tempfile.TemporaryDirectory() as d:
        session = build_session(Path(d) / "session.mcap", seconds=seconds, hands=("right", "left"),
                                cameras=() if args.quick else CAMERAS)
        msgs = load_frames(session)
        n = sum(1 for topic, _, _ in msgs if topic == topics.VR_RIGHT_HAND)
        ratios, levr_fps, ref_fps = [], [], []
        last = {}
        for i in range(pairs):
            lw, lc, lout = run_levr(params, msgs, model)
            emit(run="levr", pair=i, frames=n, wall_s=lw, cpu_s=lc, fps_per_core=n / lc, fps_wall=n / lw,
                 ms_per_frame_cpu=lc / n * 1e3)
            rw, rc, rout = run_reference(params, msgs, model)
            emit(run="reference", pair=i, frames=n, wall_s=rw, cpu_s=rc, fps_per_core=n / rc, fps_wall=n / rw,
                 ms_per_frame_cpu=rc / n * 1e3)
            ratios.append((n / lc) / (n / rc))
            levr_fps.append(n / lc)
            ref_fps.append(n / rc)
            last = {"levr": lout, "reference": rout}

        # quality of the last pair's outputs
        lout, rout = last["levr"], last["reference"]
        q_levr_hand = np.array([h.position for _, h in lout])
        q_ref_hand = np.array([q[model.to_levr] for *_, q, _ in rout])
        tip_levr = fingertip_error_mm(model, params, msgs, q_levr_hand)
        tip_ref = fingertip_error_mm(model, params, msgs, q_ref_hand)
        ref_pose_err = max(float(np.linalg.norm(geofikpy.franka_fk(q.tolist(), "E")[:3, 3] - T_E[:3, 3]))
                           for q, ok, _, _, T_E in rout if ok) * 1e3
        emit(result="quality", frames=n,
             fingertip_error_mm_levr=tip_levr, fingertip_error_mm_reference=tip_ref,
             arm_score_mean_levr=float(np.mean([a.objective for a, _ in lout if a.hold == pb.HOLD_NONE])),
             arm_score_mean_reference=float(np.mean([s for _, ok, s, _, _ in rout if ok])),
             ik_failures_levr=sum(a.hold != pb.HOLD_NONE for a, _ in lout),
             ik_failures_reference=sum(not ok for _, ok, *_ in rout),
             ik_position_error_mm_max_levr=max(a.position_error_mm for a, _ in lout),
             ik_position_error_mm_max_reference=ref_pose_err,
             branch_switches_levr=int(sum(a.branch != b.branch for (a, _), (b, _) in zip(lout, lout[1:], strict=False))))
        every = 1 if args.quick else 2
        diffs, diffs_vec = hand_objective_same_frames(params, msgs, model, every)
        emit(result="hand_objective_same_frames", frames=int(diffs.size),
             levr_minus_reference_max=float(diffs.max()), levr_minus_reference_mean=float(diffs.mean()),
             frames_worse_than_1e_6=int((diffs > 1e-6).sum()), frames_better=int((diffs < 0).sum()),
             vector_term_only_max=float(diffs_vec.max()), vector_term_only_mean=float(diffs_vec.mean()))

        arm_diffs, arm_ref_fail = arm_score_same_frames(params, model, lout)
        emit(result="arm_score_same_frames", frames=int(arm_diffs.size + arm_ref_fail),
             reference_failures=arm_ref_fail, levr_minus_reference_mean=float(arm_diffs.mean()),
             levr_minus_reference_min=float(arm_diffs.min()), frames_levr_lower_than_1e_6=int((arm_diffs < -1e-6).sum()))

        w, c = time.perf_counter(), time.process_time()
        r = retarget_session(session, params, Path(d) / "session.retarget.mcap")
        w, c = time.perf_counter() - w, time.process_time() - c
        emit(run="levr_retarget_session_end_to_end", frames=r.metrics.frames, wall_s=w, cpu_s=c,
             fps_per_core=r.metrics.frames / c, session_bytes=session.stat().st_size)

        ratio = statistics.median(ratios)
        emit(result="ratio", frames=n, pairs=pairs, levr_fps_per_core_median=statistics.median(levr_fps),
             reference_fps_per_core_median=statistics.median(ref_fps), ratio_median=ratio, target=5.0,
             hand_objective_never_worse=bool(diffs.max() <= 1e-6), fingertip_error_no_worse=bool(tip_levr <= tip_ref))
        print(f"B2: arm J on the same targets and q_prev: levr − reference mean {arm_diffs.mean():+.2g}, "
              f"min {arm_diffs.min():+.2g}; the reference's full-range Brent found nothing on {arm_ref_fail} of "
              f"{arm_diffs.size + arm_ref_fail} frames, levr on none")
        print(f"B2: hand objective on the same frames: levr − reference max {diffs.max():+.2g}, mean {diffs.mean():+.2g} "
              f"({int((diffs > 1e-6).sum())} of {diffs.size} frames worse than 1e-6); fingertip error "
              f"{tip_levr:.2f} mm vs {tip_ref:.2f} mm")
        print(f"B2: levr retargets {ratio:.1f}x the reference's frames/s per core (median of {pairs} pairs; "
              f"{statistics.median(levr_fps):.0f} vs {statistics.median(ref_fps):.0f} frames/s per core; target >= 5x)")


if __name__ == "__main__":
    main()
