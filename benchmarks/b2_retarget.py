"""B2 / B2e — offline retarget: frames/s per core, arm + end effector, on the reference session.

The workload (BENCHMARKS.md): 2 hands at 70 Hz (the right hand drives the robot: 4200 tracking
frames in 60 s), plus 3 cameras 320×240 at 30 fps, arm state at 1 kHz and hand state at 100 Hz in
the file for the end-to-end run.

- levr: `RetargetPipeline.step` over the session's decoded `/vr/*` and `/session/events`
  messages, onto the embodiment (its IK plugin; DexPilot for hands, pinch → opening for grippers).
- reference, per embodiment: the same frame maths, then
  - arm: for Franka kinematics GeoFIK with a bounded Brent q7 search over the whole q7 range
    (scipy, xatol 1e-6, ≤ 100 iterations, maximising the same J); for any other arm a plain
    damped-least-squares IK (tests/fixtures/references.py: λ 0.05, ≤ 100 steps, warm started);
  - hand: dex-retargeting 0.5's DexPilot on the same hand URDF (adapted to levr's operator frame),
    its own low-pass at the same α; a gripper has no reference and runs levr's mapping on both sides.

Runs alternate (levr, reference) per pair, each from a fresh state; frames/s per core = frames ÷
process CPU seconds (wall beside it). Quality on the same frames: the hand objective per frame from a
common warm start (levr − reference: must never be worse), the fingertip-vector error of the
commanded hand, IK failures and pose errors, and for GeoFIK the redundancy score J on the same
targets. One JSON line per result; a summary line per embodiment and the ratios are printed last.

    python benchmarks/b2_retarget.py                    # B2: franka_xhand, 60 s session, 3 pairs
    python benchmarks/b2_retarget.py --embodiments      # B2e: every built-in, + franka_xhand on the numeric IK
    python benchmarks/b2_retarget.py --embodiments ur5_allegro so101 --seconds 20
    python benchmarks/b2_retarget.py --quick            # 5 s session without cameras, 1 pair (CI smoke)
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
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import geofikpy  # noqa: E402
from scipy.optimize import minimize_scalar  # noqa: E402

from benchmarks._common import emitter  # noqa: E402
from levr_log.embodiment import Robot, builtin_names, load_embodiment, parse_embodiment  # noqa: E402
from levr_log.embodiment.model import resolve_path  # noqa: E402
from levr_log.log import SessionReader, topics  # noqa: E402
from levr_log.log.pb import levr_pb2 as pb  # noqa: E402
from levr_log.retarget import RetargetPipeline, load_params, retarget_session  # noqa: E402
from levr_log.retarget.ee import make_branch  # noqa: E402
from levr_log.retarget.ee.hand import hand as H  # noqa: E402
from levr_log.retarget.ee.hand.hand import HandBranch  # noqa: E402
from levr_log.retarget.frames import Anchor, intent_target, matrix_to_quat, pose_matrix, quat_to_matrix  # noqa: E402
from levr_log.retarget.ik.geofik import GeofikIK  # noqa: E402
from tests.fixtures.references import DexReference, PlainDLS  # noqa: E402
from tests.fixtures.sessions import build_session  # noqa: E402

CAMERAS = ("overhead", "third_person", "wrist")
NUMERIC = "+numeric"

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


def embodiment(name: str) -> tuple[Robot, bool]:
    """(robot, its reference IK is GeoFIK). `NAME+numeric`: the built-in on the numeric IK plugin."""
    base = name.removesuffix(NUMERIC)
    geofik = load_embodiment(base).spec.arm.ik.type == "geofik"
    if not name.endswith(NUMERIC):
        return load_embodiment(base), geofik
    path = resolve_path(base)
    data = yaml.safe_load(path.read_text())
    data["arm"]["ik"] = {"type": "numeric"}
    return parse_embodiment(yaml.safe_dump(data), source=name, base_dir=path.parent, label=name), geofik


# -- the reference pipeline -----------------------------------------------------------------------------
class GeofikBrent:
    """The reference's Franka IK: a bounded Brent over the whole q7 range, the same J."""

    def __init__(self, robot: Robot, params) -> None:
        self.ik = GeofikIK(robot, params.arm)  # for the tool frame and FK only: its search is not used here
        lo, hi = robot.arm_limits.q_min, robot.arm_limits.q_max
        self.q7_lo, self.q7_hi = float(lo[6]), float(hi[6])
        a = params.arm
        self._wn, self._wc = a.joint_weights("neutral", 7) / (hi - lo), a.joint_weights("continuity", 7) / (hi - lo)
        self._w = (a.weights.manipulability, a.weights.neutral, a.weights.continuity)
        self._q_neutral = np.asarray(robot.neutral_arm)

    def score(self, r, R, q7, q_prev):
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

    def solve(self, T_tool: np.ndarray, q_prev: np.ndarray):
        """(q or None, J score, position error m)."""
        T_E = T_tool @ self.ik.T_tool_E
        r, R = T_E[:3, 3].tolist(), T_E[:3, :3].ravel().tolist()
        res = minimize_scalar(lambda q7: -self.score(r, R, q7, q_prev)[0], bounds=(self.q7_lo, self.q7_hi),
                              method="bounded", options={"xatol": 1e-6, "maxiter": 100})
        s, q = self.score(r, R, float(res.x), q_prev)
        if q is None:
            return None, s, np.inf
        return q, s, float(np.linalg.norm(geofikpy.franka_fk(q.tolist(), "E")[:3, 3] - T_E[:3, 3]))


class Reference:
    """What the reference does per frame, on levr's frame maths and human-vector preprocessing."""

    def __init__(self, robot: Robot, params, geofik: bool) -> None:
        self.p, self.robot = params, robot
        self.geofik = GeofikBrent(robot, params) if geofik else None
        self.dls = None if geofik else PlainDLS(robot)
        self.fk_tool = self.geofik.ik.fk_tool if geofik else robot.T_base_tool
        self.branch = HandBranch(params.hand, params.side, robot) if robot.ee_kind == "hand" else None
        self.dex = DexReference(robot, self.branch, params.hand, params.hand.filter_alpha) if self.branch else None
        self.gripper = make_branch(robot, params) if robot.ee_kind != "hand" else None
        self.anchor = None
        self.q_arm = np.asarray(robot.home_arm, dtype=float).copy()

    def step(self, msg: pb.HandTracking):
        w = msg.wrist
        p_vr = np.array([w.x, w.y, w.z])
        q_vr = np.array([w.qx, w.qy, w.qz, w.qw])
        q_vr /= np.linalg.norm(q_vr)
        if self.anchor is None:
            T = self.fk_tool(self.q_arm)
            self.anchor = Anchor(p_vr, q_vr, T[:3, 3].copy(), matrix_to_quat(T[:3, :3]))
        a = self.p.arm
        t = intent_target(self.anchor, p_vr, q_vr, a.M, a.scale, a.max_displacement_m)
        T_tool = pose_matrix(t.p_tool_base, quat_to_matrix(t.q_tool_base))
        if self.geofik is not None:
            q, score, err = self.geofik.solve(T_tool, self.q_arm)
            ok = q is not None
        else:
            q, ok, err, _ = self.dls.solve(T_tool, self.q_arm)
            score = 0.0
        if ok:
            self.q_arm = q
        lm = np.array(msg.landmarks).reshape(21, 3)
        if self.dex is not None:
            b = self.branch
            P = H.preprocess(lm, side=self.p.side, scale=b._scale, wrist_frame=self.p.hand.wrist_frame, pinky=None)
            q_ee = self.dex.retargeting.retarget(self.dex.vectors(H.human_vectors(P, b.human_origin, b.human_task)))
        else:
            q_ee = self.gripper.step(lm, False).q
        return self.q_arm.copy(), ok, score, np.asarray(q_ee, float), err


def load_frames(session: Path):
    wanted = [topics.VR_RIGHT_HAND, topics.VR_LEFT_HAND, topics.SESSION_EVENTS]
    with SessionReader([session]) as r:
        return [(m.topic, m.msg, m.log_time_ns) for m in r.messages(wanted)]


def run_levr(robot, params, msgs):
    pipe = RetargetPipeline(params, robot)
    out = []
    wall, cpu = time.perf_counter(), time.process_time()
    for topic, msg, t in msgs:
        res = pipe.step(topic, msg, t)
        if res:
            out.append((res[0][1], res[1][1]))
    return time.perf_counter() - wall, time.process_time() - cpu, out


def run_reference(robot, params, geofik, msgs):
    ref = Reference(robot, params, geofik)
    frames = [m for topic, m, _ in msgs if topic == topics.HAND_TOPICS[params.side]]
    out = []
    with quiet_stdout():
        wall, cpu = time.perf_counter(), time.process_time()
        for msg in frames:
            out.append(ref.step(msg))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return wall, cpu, out


def _frames(params, msgs):
    return [m for topic, m, _ in msgs if topic == topics.HAND_TOPICS[params.side]]


def fingertip_error_mm(branch: HandBranch, params, msgs, q_solver_order: np.ndarray) -> float:
    """Mean over frames and vectors of ‖v_robot(q) − v_human‖ (levr's metric), mm."""
    obj = branch.solver.objective
    errs = []
    for msg, q in zip(_frames(params, msgs), q_solver_order, strict=True):
        P = H.preprocess(np.array(msg.landmarks).reshape(21, 3), side=params.side, scale=branch._scale,
                         wrist_frame=params.hand.wrist_frame, pinky=None)
        V = obj.robot_vectors(q)
        errs.append(np.linalg.norm(V - H.human_vectors(P, branch.human_origin, branch.human_task), axis=1).mean())
    return float(np.mean(errs)) * 1e3


def hand_objective_same_frames(robot, params, msgs, every: int):
    """Per frame, from the reference's previous solution as a common warm start, both solvers on the
    same references: levr's objective minus the reference's (the full objective, λ term included)."""
    branch = HandBranch(params.hand, params.side, robot)
    model, solver = branch.model, branch.solver
    dex = DexReference(robot, branch, params.hand)
    q_warm = 0.5 * (model.lower + model.upper)
    diffs, diffs_vec = [], []
    for i, msg in enumerate(_frames(params, msgs)):
        P = H.preprocess(np.array(msg.landmarks).reshape(21, 3), side=params.side, scale=branch._scale,
                         wrist_frame=params.hand.wrist_frame, pinky=None)
        v = H.human_vectors(P, branch.human_origin, branch.human_task).astype(np.float32).astype(np.float64)
        q_warm = np.clip(q_warm, model.lower, model.upper)
        q_dex = np.clip(dex.solve(v, q_warm), model.lower, model.upper)
        solver.q_prev = q_warm.copy()
        res = solver.solve(v)  # keeps the pinch state in step with dex-retargeting's
        if i % every == 0:
            o = solver.objective
            ref_v, w = o._ref.copy(), o._w * solver.vs.n_vectors

            def f(q, r=ref_v, w=w, q0=q_warm, o=o):
                return o.evaluate(q, r, w, q0)

            diffs.append(f(res.q) - f(q_dex))
            diffs_vec.append(o.vector_cost(o.robot_vectors(res.q), ref_v, w) - o.vector_cost(o.robot_vectors(q_dex), ref_v, w))
        q_warm = q_dex
    return np.array(diffs), np.array(diffs_vec)


def arm_score_same_frames(robot, params, lout):
    """GeoFIK: per frame, the reference's full-range Brent on levr's target and from levr's previous
    joint vector (so both score J with the same q_prev): levr's J minus the reference's, and failures."""
    ref = GeofikBrent(robot, params)
    q_prev = np.asarray(robot.home_arm, dtype=float)
    diffs, ref_fail = [], 0
    with quiet_stdout():
        for arm, _ in lout:
            if arm.hold != pb.HOLD_NONE:
                continue
            T_tool = pose_matrix(np.array(arm.target_position), quat_to_matrix(np.array(arm.target_quaternion)))
            q, score, _ = ref.solve(T_tool, q_prev)
            if q is None:
                ref_fail += 1
            else:
                diffs.append(arm.objective - score)
            q_prev = np.array(arm.position)
    return np.array(diffs), ref_fail


def bench(name: str, session: Path, msgs, pairs: int, quick: bool, out_dir: Path) -> dict:
    robot, geofik = embodiment(name)
    params = load_params(robot.spec.params)
    n = len(_frames(params, msgs))
    ratios, levr_fps, ref_fps = [], [], []
    for i in range(pairs):
        lw, lc, lout = run_levr(robot, params, msgs)
        emit(embodiment=name, run="levr", pair=i, frames=n, wall_s=lw, cpu_s=lc, fps_per_core=n / lc,
             fps_wall=n / lw, ms_per_frame_cpu=lc / n * 1e3)
        rw, rc, rout = run_reference(robot, params, geofik, msgs)
        emit(embodiment=name, run="reference", pair=i, frames=n, wall_s=rw, cpu_s=rc, fps_per_core=n / rc,
             fps_wall=n / rw, ms_per_frame_cpu=rc / n * 1e3)
        ratios.append((n / lc) / (n / rc))
        levr_fps.append(n / lc)
        ref_fps.append(n / rc)

    arm_ms = np.array([a.compute_ns for a, _ in lout]) / 1e6
    ok = [a for a, _ in lout if a.hold == pb.HOLD_NONE]
    quality = dict(
        ik_failures_levr=len(lout) - len(ok), ik_failures_reference=sum(not r[1] for r in rout),
        ik_position_error_mm_max_levr=max((a.position_error_mm for a in ok), default=0.0),
        ik_position_error_mm_max_reference=max((r[4] for r in rout if r[1]), default=0.0) * 1e3,
        arm_ms_per_frame_mean_levr=float(arm_ms.mean()), arm_ms_per_frame_p99_levr=float(np.percentile(arm_ms, 99)),
    )
    summary = {"embodiment": name, "ik": robot.spec.arm.ik.type, "ee": robot.ee_kind,
               "reference_ik": "geofik_brent" if geofik else "plain_dls",
               "ratio_median": statistics.median(ratios), "levr_fps_per_core_median": statistics.median(levr_fps),
               "reference_fps_per_core_median": statistics.median(ref_fps), **quality}
    if robot.ee_kind == "hand":
        branch = HandBranch(params.hand, params.side, robot)
        q_levr = np.array([np.asarray(h.position)[branch.model.from_ee] for _, h in lout])
        q_ref = np.array([r[3] for r in rout])
        diffs, diffs_vec = hand_objective_same_frames(robot, params, msgs, 1 if quick else 2)
        summary.update(
            fingertip_error_mm_levr=fingertip_error_mm(branch, params, msgs, q_levr),
            fingertip_error_mm_reference=fingertip_error_mm(branch, params, msgs, q_ref),
            hand_objective_frames=int(diffs.size), hand_objective_levr_minus_reference_max=float(diffs.max()),
            hand_objective_levr_minus_reference_mean=float(diffs.mean()),
            hand_frames_worse_than_1e_6=int((diffs > 1e-6).sum()), hand_vector_term_only_max=float(diffs_vec.max()))
    if geofik and robot.spec.arm.ik.type == "geofik":
        arm_diffs, arm_ref_fail = arm_score_same_frames(robot, params, lout)
        summary.update(arm_score_frames=int(arm_diffs.size + arm_ref_fail), arm_score_reference_failures=arm_ref_fail,
                       arm_score_levr_minus_reference_mean=float(arm_diffs.mean()),
                       arm_score_levr_minus_reference_min=float(arm_diffs.min()))
    w, c = time.perf_counter(), time.process_time()
    r = retarget_session(session, params, out_dir / f"session.retarget.{name}.mcap", robot=robot)
    summary.update(end_to_end_fps_per_core=r.metrics.frames / (time.process_time() - c),
                   end_to_end_wall_s=time.perf_counter() - w)
    emit(result="embodiment", frames=n, pairs=pairs, **summary)
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--quick", action="store_true", help="5 s session without cameras, 1 pair (CI smoke)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--pairs", type=int, default=None)
    ap.add_argument("--embodiments", nargs="*", default=None, metavar="NAME",
                    help=f"B2e: these embodiments (none given: every built-in and franka_xhand{NUMERIC})")
    args = ap.parse_args()
    seconds = args.seconds or (5.0 if args.quick else 60.0)
    pairs = args.pairs or (1 if args.quick else 3)
    if args.embodiments is None:
        names, target = ["franka_xhand"], 5.0
    else:
        names, target = args.embodiments or [*builtin_names(), f"franka_xhand{NUMERIC}"], 3.0
    with tempfile.TemporaryDirectory() as d:
        cams = () if args.quick or args.embodiments is not None else CAMERAS
        session = build_session(Path(d) / "session.mcap", seconds=seconds, hands=("right", "left"), cameras=cams)
        msgs = load_frames(session)
        results = [bench(name, session, msgs, pairs, args.quick, Path(d)) for name in names]
    for s in results:
        hand = ""
        if "hand_objective_levr_minus_reference_max" in s:
            hand = (f"; hand objective levr − dex-retargeting max {s['hand_objective_levr_minus_reference_max']:+.2g} "
                    f"({s['hand_frames_worse_than_1e_6']} of {s['hand_objective_frames']} frames worse than 1e-6), "
                    f"fingertip error {s['fingertip_error_mm_levr']:.2f} vs {s['fingertip_error_mm_reference']:.2f} mm")
        arm = ""
        if "arm_score_levr_minus_reference_mean" in s:
            arm = (f"; arm J levr − reference mean {s['arm_score_levr_minus_reference_mean']:+.2g}, min "
                   f"{s['arm_score_levr_minus_reference_min']:+.2g}, reference found nothing on "
                   f"{s['arm_score_reference_failures']} of {s['arm_score_frames']}")
        print(f"B2 {s['embodiment']} ({s['ik']} IK, {s['ee']}; reference {s['reference_ik']}): "
              f"{s['ratio_median']:.1f}x frames/s per core ({s['levr_fps_per_core_median']:.0f} vs "
              f"{s['reference_fps_per_core_median']:.0f}; target >= {target:g}x); arm IK "
              f"{s['arm_ms_per_frame_mean_levr']:.3f} ms/frame (p99 {s['arm_ms_per_frame_p99_levr']:.3f}), failures "
              f"{s['ik_failures_levr']} vs {s['ik_failures_reference']}, max position error "
              f"{s['ik_position_error_mm_max_levr']:.3f} vs {s['ik_position_error_mm_max_reference']:.3f} mm{arm}{hand}")


if __name__ == "__main__":
    main()
