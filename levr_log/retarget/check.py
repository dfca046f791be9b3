"""`levr embodiments check`: prove an embodiment file works before recording with it.

Every check runs the real parts — the embodiment's Pinocchio kinematics, its IK plugin with its
retargeting parameters, its end-effector branch, its MuJoCo scene — and says in one line what
it measured:
- limits: home and neutral inside the position limits;
- kinematics: Pinocchio's tool pose and hand targets equal MuJoCo's on the sim scene (an
  independent URDF parser and FK) at random joint vectors, ≤ 1 µm;
- reach: the tool's distance from the base over the joint box (what the operator can span);
- IK round trips: poses from the FK of random joint vectors are solved again from home (cold) to
  1 mm / 0.5°, and a path through them is tracked warm without jumps;
- end effector: every driven joint moves a target link (else it is never retargeted), home
  inside limits, targets at distinct places; a gripper opens and closes monotonically;
- sim: the scene compiles and holds home for 1 s of simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from levr_log.embodiment import Robot
from levr_log.embodiment.sim import scene_xml
from levr_log.retarget.ee import make_branch
from levr_log.retarget.ik import make_ik
from levr_log.retarget.params import RetargetParams, load_params

FK_TOL_M = 1e-6
IK_TOL_M, IK_TOL_DEG = 1e-3, 0.5
HOLD_TOL_RAD = 0.05


@dataclass
class Item:
    name: str
    ok: bool
    detail: str


@dataclass
class Report:
    robot: str
    items: list[Item] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(i.ok for i in self.items)

    def add(self, name: str, ok: bool, detail: str) -> None:
        self.items.append(Item(name, bool(ok), detail))


def check_embodiment(robot: Robot, params: RetargetParams | None = None, samples: int = 100, seed: int = 0,
                     progress: Callable[[str], None] | None = None) -> Report:
    params = params or load_params(robot.spec.params)
    rng = np.random.default_rng(seed)
    rep = Report(robot.name)
    for name, fn in (("limits", _limits), ("kinematics", _kinematics), ("reach", _reach), ("ik", _ik),
                     ("end effector", _end_effector), ("sim", _sim)):
        if progress:
            progress(name)
        try:
            fn(robot, params, rng, samples, rep)
        except Exception as e:  # noqa: BLE001 — a check that cannot run is a failed check, said in one line
            rep.add(name, False, f"could not run: {type(e).__name__}: {str(e).splitlines()[0][:160] if str(e) else ''}")
    return rep


def _random_q(robot: Robot, rng: np.random.Generator, n: int, margin: float = 0.05) -> np.ndarray:
    lo, hi = robot.arm_limits.q_min, robot.arm_limits.q_max
    span = hi - lo
    return lo + margin * span + (1 - 2 * margin) * span * rng.random((n, robot.arm_dof))


def _limits(robot: Robot, params, rng, samples, rep: Report) -> None:
    bad = []
    for label, q, lim in (("arm home", robot.home_arm, robot.arm_limits), ("arm neutral", robot.neutral_arm, robot.arm_limits),
                          ("end-effector home", robot.home_ee, robot.ee_limits)):
        out = [n for n, v, lo, hi in zip(lim.names, q, lim.q_min, lim.q_max, strict=True) if not lo <= v <= hi]
        if out:
            bad.append(f"{label} outside the limits at {', '.join(out)}")
    rep.add("limits", not bad, "; ".join(bad) or
            f"home and neutral inside the limits of {robot.arm_dof} arm and {robot.ee_dof} end-effector joints")


def _mj(robot: Robot) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(scene_xml(robot))
    return model, mujoco.MjData(model)


def _set(model, data, names, values) -> None:
    for n, v in zip(names, values, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(n).id]] = v


def _mj_pose(model, data, kind: str, name: str) -> np.ndarray:
    T = np.eye(4)
    if kind == "site":
        T[:3, :3], T[:3, 3] = data.site(name).xmat.reshape(3, 3), data.site(name).xpos
    else:
        T[:3, :3], T[:3, 3] = data.body(name).xmat.reshape(3, 3), data.body(name).xpos
    return T


def _kinematics(robot: Robot, params, rng, samples, rep: Report) -> None:
    model, data = _mj(robot)
    base = robot.spec.arm.base_link
    frame = getattr(robot.spec.end_effector, "frame", None)
    tool_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "levr_tool") >= 0
    if not tool_site and frame is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame.link) < 0:
        rep.add("kinematics", False, f"the sim scene has no body {frame.link!r} to compare the tool frame with")
        return
    hand = make_branch(robot, params).model if robot.hand is not None else None
    worst_tool = worst_tip = 0.0
    for q in _random_q(robot, rng, max(10, samples // 5)):
        mujoco.mj_resetData(model, data)
        _set(model, data, robot.arm_joints, q)
        q_ee = robot.ee_limits.q_min + (robot.ee_limits.q_max - robot.ee_limits.q_min) * rng.random(robot.ee_dof)
        _set(model, data, robot.ee_joints, q_ee)
        for m in (robot.ee_urdf.mimic.values() if robot.ee_urdf else ()):
            if m.leader in robot.ee_joints:
                _set(model, data, [m.joint], [m.multiplier * q_ee[robot.ee_joints.index(m.leader)] + m.offset])
        mujoco.mj_kinematics(model, data)
        T_w_base = _mj_pose(model, data, "body", base)
        if tool_site:
            T_w_tool = _mj_pose(model, data, "site", "levr_tool")
        elif frame is not None:
            T_w_tool = _mj_pose(model, data, "body", frame.link) @ _frame_pose(frame)
        else:
            T_w_tool = _mj_pose(model, data, "body", robot.spec.arm.flange_link) @ robot.T_flange_tool
        T_mj = np.linalg.inv(T_w_base) @ T_w_tool
        T_pin = robot.T_base_tool(q)
        worst_tool = max(worst_tool, float(np.abs(T_mj - T_pin).max()))
        if hand is not None:
            T_tool_w = np.linalg.inv(T_w_tool)
            p_mj = np.array([(T_tool_w @ np.append(data.site(n).xpos, 1.0))[:3] for n in robot.hand.targets.tips])
            worst_tip = max(worst_tip, float(np.abs(p_mj - hand.tips(q_ee[hand.from_ee])).max()))
    ok = worst_tool <= FK_TOL_M and worst_tip <= FK_TOL_M
    tips = f", hand targets in F {worst_tip:.1e} m" if hand is not None else ""
    rep.add("kinematics", ok, f"Pinocchio vs MuJoCo on the sim scene: tool pose {worst_tool:.1e}{tips} (max over "
            f"{max(10, samples // 5)} random joint vectors; ≤ {FK_TOL_M:g})")


def _frame_pose(frame) -> np.ndarray:
    from levr_log.embodiment.kinematics import pose

    return pose(frame.pose.xyz_m, frame.pose.rpy_rad)


def _reach(robot: Robot, params, rng, samples, rep: Report) -> None:
    d = np.array([np.linalg.norm(robot.T_base_tool(q)[:3, 3]) for q in _random_q(robot, rng, samples * 5, 0.0)])
    home = float(np.linalg.norm(robot.T_base_tool(robot.home_arm)[:3, 3]))
    rep.add("reach", d.max() > 0.05, f"tool {d.min():.2f}–{d.max():.2f} m from the base over the joint box; "
            f"{home:.2f} m at home")


def _ik(robot: Robot, params, rng, samples, rep: Report) -> None:
    ik = make_ik(robot, params.arm)
    qs = _random_q(robot, rng, samples, 0.15)
    solved, worst_p, worst_r = 0, 0.0, 0.0
    failed: list[str] = []
    for q in qs:
        T = robot.T_base_tool(q)
        s = ik.solve(T, np.asarray(robot.home_arm, float), True)
        if s.q is None:
            failed.append("no solution")
            continue
        T2 = robot.T_base_tool(s.q)
        ep = float(np.linalg.norm(T2[:3, 3] - T[:3, 3]))
        er = math.degrees(float(np.linalg.norm(pin.log3(T[:3, :3] @ T2[:3, :3].T))))
        worst_p, worst_r = max(worst_p, ep), max(worst_r, er)
        if ep <= IK_TOL_M and er <= IK_TOL_DEG:
            solved += 1
    rate = solved / len(qs)
    rep.add("ik cold", rate >= 0.9, f"{robot.spec.arm.ik.type} IK solved {solved}/{len(qs)} random reachable poses from "
            f"home to {IK_TOL_M * 1e3:g} mm / {IK_TOL_DEG:g}° (worst solved {worst_p * 1e3:.3f} mm, {worst_r:.3f}°)")
    # a smooth path from home: joint-space interpolation to a random pose, 2 mm tool steps or less
    q_goal = qs[0]
    T0, T1 = robot.T_base_tool(robot.home_arm), robot.T_base_tool(q_goal)
    steps = max(10, int(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / 0.002))
    q_prev = np.asarray(robot.home_arm, float)
    holds, jump = 0, 0.0
    for k, a in enumerate(np.linspace(0.0, 1.0, steps)):
        T = robot.T_base_tool((1 - a) * robot.home_arm + a * q_goal)
        s = ik.solve(T, q_prev, k == 0)
        if s.q is None:
            holds += 1
            continue
        jump = max(jump, float(np.abs(s.q - q_prev).max()))
        q_prev = s.q
    rep.add("ik tracking", holds == 0 and jump < 0.2,
            f"a {steps}-step path from home tracked warm: {holds} holds, largest joint step {jump:.3f} rad")


def _end_effector(robot: Robot, params, rng, samples, rep: Report) -> None:
    kind = robot.ee_kind
    if kind == "none":
        rep.add("end effector", True, "none: nothing to retarget")
        return
    branch = make_branch(robot, params)
    if kind == "gripper":
        from levr_log.retarget.ee.gripper.gripper import opening_fraction

        f = [opening_fraction(d, params.gripper.closed_dist_m, params.gripper.open_dist_m) for d in np.linspace(0, 0.2, 50)]
        mono = all(b >= a for a, b in zip(f, f[1:], strict=False)) and f[0] == 0.0 and f[-1] == 1.0
        rep.add("end effector", mono, f"gripper {', '.join(robot.ee_joints)}: opening monotonic in the pinch distance, "
                f"closed {np.round(branch.closed, 4).tolist()} → open {np.round(branch.opened, 4).tolist()}")
        return
    m = branch.model
    q = np.asarray(robot.home_ee, float)[m.from_ee]
    P, J = m.tips_and_jacobians(q)
    idle = [m.joint_names[k] for k in range(m.nq) if np.abs(J[:, :, k]).max() < 1e-9]
    gaps = [np.linalg.norm(P[i] - P[j]) for i in range(len(P)) for j in range(i + 1, len(P))]
    ok = not idle and min(gaps, default=1.0) > 1e-3
    rep.add("end effector", ok, (f"joints that move no target link (never retargeted): {', '.join(idle)}; " if idle else "")
            + f"hand {robot.hand.targets.kind} on {len(P)} targets, {m.nq} joints; targets at home "
            f"{np.linalg.norm(P, axis=1).min() * 1e3:.0f}–{np.linalg.norm(P, axis=1).max() * 1e3:.0f} mm from the wrist point")


def _sim(robot: Robot, params, rng, samples, rep: Report) -> None:
    model, data = _mj(robot)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key < 0:
        rep.add("sim", False, "the sim scene has no `home` keyframe")
        return
    mujoco.mj_resetDataKeyframe(model, data, key)
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
    adr = [model.jnt_qposadr[model.joint(n).id] for n in robot.arm_joints]
    drift = float(np.abs(data.qpos[adr] - robot.home_arm).max())
    rep.add("sim", drift < HOLD_TOL_RAD and np.isfinite(data.qpos).all(),
            f"scene compiles ({model.nbody} bodies, {model.nu} actuators) and holds home for 1 s of sim time "
            f"(drift {drift:.4f} rad)")
