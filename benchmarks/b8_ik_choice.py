"""B8 — the numerical IK plugin against pink (task-based differential IK on the same Pinocchio model).

Why levr's `numeric` plugin (damped least squares on Pinocchio, warm-started, cold restarts) and not
a maintained library: measured here on each numeric-IK arm, the same targets for both —
- tracking: a smooth random joint-space path, its tool poses as targets, each solve warm-started
  from the previous solution (what live teleoperation does), and
- cold: random reachable poses solved from the home pose (first frame, re-anchor, after a failure).
Success: ≤ 1 mm and ≤ 0.5° (5-DOF arms: ≤ 1 mm, orientation reported). pink 4.x with the daqp QP
solver, a FrameTask on levr's tool frame, iterated to convergence (≤ 100 steps); it needs
`pip install pin-pink daqp` (not a levr dependency: this benchmark says so and stops without it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._common import emitter  # noqa: E402
from levr_log.embodiment import load_embodiment  # noqa: E402
from levr_log.retarget import load_params  # noqa: E402
from levr_log.retarget.ik import make_ik  # noqa: E402

emit = emitter("b8_ik_choice")


def pose_error(T: np.ndarray, T_goal: np.ndarray) -> tuple[float, float]:
    dp = float(np.linalg.norm(T[:3, 3] - T_goal[:3, 3])) * 1e3
    R = T[:3, :3].T @ T_goal[:3, :3]
    return dp, float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


class PinkIK:
    def __init__(self, robot) -> None:
        import pink
        from pink.tasks import FrameTask

        self.pink, self.robot = pink, robot
        m, _, _ = robot._tool
        keep = set(robot.arm_joints)
        lock = [m.getJointId(n) for n in list(m.names)[1:] if n not in keep]
        q_ref = robot.arm.full_q(robot.home_arm)
        self.model = pin.buildReducedModel(m, lock, q_ref) if lock else m
        self.data = self.model.createData()
        w_rot = 1.0 if robot.arm_dof >= 6 else 1e-3  # 5-DOF: position first, as levr's plugin
        self.task = FrameTask("levr_tool", position_cost=1.0, orientation_cost=w_rot)

    def solve(self, T_goal: np.ndarray, q0: np.ndarray, iters: int = 100, dt: float = 0.1) -> np.ndarray:
        from pink import solve_ik

        cfg = self.pink.Configuration(self.model, self.data, q0.copy())
        self.task.set_target(pin.SE3(T_goal[:3, :3], T_goal[:3, 3]))
        for _ in range(iters):
            v = solve_ik(cfg, [self.task], dt, solver="daqp", safety_break=False)
            cfg.integrate_inplace(v, dt)
            e = self.task.compute_error(cfg)
            if np.linalg.norm(e[:3]) < 1e-4 and (self.robot.arm_dof < 6 or np.linalg.norm(e[3:]) < 1e-3):
                break
        return np.array(cfg.q)


def targets(robot, n: int, rng: np.random.Generator, tracking: bool) -> list[np.ndarray]:
    lo, hi = robot.arm_limits.q_min, robot.arm_limits.q_max
    lo, hi = lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)
    if not tracking:
        return [rng.uniform(lo, hi) for _ in range(n)]
    q, v, out = robot.home_arm.copy(), np.zeros(robot.arm_dof), []
    for _ in range(n):  # a smooth random walk at ≤ ~1 rad/s sampled at 70 Hz
        v = 0.95 * v + rng.normal(0, 0.002, robot.arm_dof)
        q = np.clip(q + v, lo, hi)
        out.append(q.copy())
    return out


def bench(name: str, n: int, tracking: bool, seed: int) -> dict:
    robot = load_embodiment(name)
    params = load_params(robot.spec.params)
    levr = make_ik(robot, params.arm)
    pink_ik = PinkIK(robot)
    qs = targets(robot, n, np.random.default_rng(seed), tracking)
    goals = [robot.T_base_tool(q) for q in qs]
    row = {"embodiment": name, "arm_dof": robot.arm_dof, "mode": "tracking" if tracking else "cold", "targets": n}
    for who in ("levr", "pink"):
        q_prev, ok, worst, t = robot.home_arm.copy(), 0, (0.0, 0.0), 0.0
        for k, T in enumerate(goals):
            start = q_prev if tracking else robot.home_arm
            t0 = time.perf_counter()
            if who == "levr":
                sol = levr.solve(T, start, cold=not tracking or k == 0)
                q = sol.q if sol.q is not None else start
            else:
                q = pink_ik.solve(T, start)
            t += time.perf_counter() - t0
            dp, dr = pose_error(robot.T_base_tool(q), T)
            good = dp <= 1.0 and (robot.arm_dof < 6 or dr <= 0.5)
            ok += good
            if good:
                worst = (max(worst[0], dp), max(worst[1], dr))
            q_prev = q if good else q_prev
        row[f"{who}_success"] = ok / n
        row[f"{who}_ms_per_solve"] = t * 1e3 / n
        row[f"{who}_worst_solved_mm_deg"] = worst
    emit(**row)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer targets")
    args = ap.parse_args()
    try:
        import pink  # noqa: F401
    except ImportError:
        raise SystemExit("B8 compares against pink, which is not installed: pip install pin-pink daqp") from None
    n = 40 if args.quick else 300
    lines = []
    for name in ("ur5_allegro", "so101"):
        for tracking in (True, False):
            r = bench(name, n, tracking, seed=1)
            lines.append(f"B8 {name} ({r['arm_dof']}-DOF) {r['mode']}: levr numeric {100 * r['levr_success']:.0f} % in "
                         f"{r['levr_ms_per_solve']:.2f} ms/solve, pink+daqp {100 * r['pink_success']:.0f} % in "
                         f"{r['pink_ms_per_solve']:.2f} ms/solve ({r['pink_ms_per_solve'] / r['levr_ms_per_solve']:.1f}× "
                         f"levr's time), {n} targets")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
