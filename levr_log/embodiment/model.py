"""A loaded embodiment: the YAML resolved into URDFs, joint groups, limits, frames and kinematics.

Everything a stage needs about the robot comes from this object, passed in — no stage imports a
robot's constants. Joint groups: the **arm** (its driven joints, base → flange) and the **end
effector** (a hand's or a gripper's driven joints; mimic followers are not actions, the URDF drives
them). The action vector is the arm's joints, then the end effector's, by name.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from levr_log import config
from levr_log.embodiment import urdf as U
from levr_log.embodiment.kinematics import Chain, pose, rooted_at
from levr_log.embodiment.limits import JointLimits
from levr_log.embodiment.spec import FINGERS, Embodiment, GripperEE, HandEE, NoEE
from levr_log.embodiment.spec import JointLimits as LimitSpec
from levr_log.errors import UserError

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
DEFAULT = "franka_xhand"
MEDIAPIPE_TIP = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "little": 20}


class EmbodimentError(UserError):
    """An embodiment file that cannot be used; one sentence naming the file and the key."""


@dataclass(frozen=True)
class HandTargets:
    """What the hand optimiser matches, resolved: robot links in the hand model, and the MediaPipe
    indices of the human points each follows (`vector`: origin/task pairs; `position`: points;
    `dexpilot`: fingertips, thumb first)."""

    kind: str
    tips: tuple[str, ...] = ()
    human_tips: tuple[int, ...] = ()
    origin_links: tuple[str, ...] = ()
    task_links: tuple[str, ...] = ()
    human_origin: tuple[int, ...] = ()
    human_task: tuple[int, ...] = ()


@dataclass
class HandModel:
    """The hand as its optimiser sees it: a Chain over the driven hand joints, the operator frame F
    (MANO axes, at the robot's wrist point), and what it matches."""

    chain: Chain
    T_root_F: np.ndarray  # F in the chain's root frame (at the hand's rest pose; F is rigid)
    targets: HandTargets
    hand_scale: float

    @functools.cached_property
    def T_F_root(self) -> np.ndarray:
        return np.linalg.inv(self.T_root_F)


@dataclass
class Robot:
    spec: Embodiment
    source: str  # where it came from: a built-in's name or a file path
    arm_urdf: U.Urdf
    ee_urdf: U.Urdf | None
    arm: Chain
    arm_limits: JointLimits
    ee_limits: JointLimits
    home_arm: np.ndarray
    neutral_arm: np.ndarray
    home_ee: np.ndarray
    T_flange_tool: np.ndarray  # flange → the tool frame the arm follows the operator's wrist with
    T_flange_ee_root: np.ndarray  # flange → the end effector's root link
    hand: HandModel | None = None
    gripper_open: np.ndarray | None = None
    gripper_closed: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)

    # -- names ------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def hash(self) -> str:
        return self.spec.hash

    @property
    def action_hash(self) -> str:
        return self.spec.action_hash

    @property
    def arm_joints(self) -> tuple[str, ...]:
        return self.arm.joints

    @property
    def ee_joints(self) -> tuple[str, ...]:
        return self.ee_limits.names

    @property
    def ee_kind(self) -> str:
        return self.spec.end_effector.kind

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.arm_joints + self.ee_joints

    @property
    def arm_dof(self) -> int:
        return len(self.arm_joints)

    @property
    def ee_dof(self) -> int:
        return len(self.ee_joints)

    # -- kinematics ---------------------------------------------------------------------------------
    @functools.cached_property
    def _frames(self) -> tuple[int, int]:
        return self.arm.frame_id(self.spec.arm.base_link), self.arm.frame_id(self.spec.arm.flange_link)

    @functools.cached_property
    def _tool(self) -> tuple[pin.Model, pin.Data, int]:
        """The arm's model re-rooted at its base, with the tool as a frame: one FK call gives the
        tool pose and Jacobian in the base frame."""
        base, flange = self._frames
        m = rooted_at(self.arm.model, np.linalg.inv(self.arm.placement(self.home_arm, base)))
        f = m.frames[flange]
        T = self.T_flange_tool
        tool = m.addFrame(pin.Frame("levr_tool", f.parentJoint, flange, f.placement * pin.SE3(T[:3, :3], T[:3, 3]),
                                    pin.FrameType.OP_FRAME))
        return m, m.createData(), tool

    def T_base_flange(self, q_arm: np.ndarray) -> np.ndarray:
        """4×4 flange pose in the arm's base frame, metres."""
        m, d, _ = self._tool
        pin.forwardKinematics(m, d, self.arm.full_q(q_arm))
        return np.array(pin.updateFramePlacement(m, d, self._frames[1]).homogeneous)

    def T_base_tool(self, q_arm: np.ndarray) -> np.ndarray:
        m, d, tool = self._tool
        pin.forwardKinematics(m, d, self.arm.full_q(q_arm))
        return np.array(pin.updateFramePlacement(m, d, tool).homogeneous)

    def tool_pose_and_jacobian(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose in the base frame and its 6×n Jacobian (linear at the tool point, angular;
        base-frame axes)."""
        m, d, tool = self._tool
        pin.computeJointJacobians(m, d, self.arm.full_q(q_arm))
        T = np.array(pin.updateFramePlacement(m, d, tool).homogeneous)
        return T, pin.getFrameJacobian(m, d, tool, pin.LOCAL_WORLD_ALIGNED) @ self.arm.A

    def urdf_text(self) -> str:
        """One URDF of the whole robot (arm + mounted end effector), for viewers and the sim."""
        ee = self.spec.end_effector
        if self.ee_urdf is None or self.ee_urdf.path == self.arm_urdf.path:
            return U.compose(self.arm_urdf, None, "", "", (), (), self.spec.name)
        return U.compose(self.arm_urdf, self.ee_urdf, self.spec.arm.flange_link, ee.root_link,
                         ee.mount.xyz_m, ee.mount.rpy_rad, self.spec.name)

    def to_yaml(self) -> str:
        return self.spec.to_yaml()


# -- loading ------------------------------------------------------------------------------------------
def builtin_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def resolve_path(spec: str | os.PathLike[str]) -> Path:
    path = Path(spec)
    if path.is_file():
        return path
    if (BUILTIN_DIR / f"{spec}.yaml").is_file():
        return BUILTIN_DIR / f"{spec}.yaml"
    raise EmbodimentError(f"{spec}: no such embodiment file (built-in embodiments: {', '.join(builtin_names())})")


def load_embodiment(spec: str | os.PathLike[str] = DEFAULT) -> Robot:
    """A built-in by name or a YAML file, resolved and checked; a problem is one sentence."""
    path = resolve_path(spec)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise EmbodimentError(f"{path}: cannot be read ({type(e).__name__})") from None
    return parse_embodiment(text, source=str(path), base_dir=path.parent,
                            label=path.stem if path.parent == BUILTIN_DIR else str(path))


def parse_embodiment(text: str, source: str = "<embodiment>", base_dir: Path | None = None,
                     label: str | None = None) -> Robot:
    data = config.load_yaml(text, source, EmbodimentError)
    if not isinstance(data, dict):
        raise EmbodimentError(f"{source}: must be a YAML mapping (starting with `version: 1`)")
    if base_dir is not None:
        data = _absolute_refs(data, base_dir)  # the resolved YAML (what sessions record) stands alone
    ee = data.get("end_effector")
    if isinstance(ee, dict) and ee.get("dex_retargeting"):
        data = {**data, "end_effector": _with_dex_retargeting(ee, base_dir, source)}
    spec = config.validate(Embodiment, data, source, EmbodimentError)
    try:
        return _build(spec, base_dir, label or source)
    except U.UrdfError as e:
        raise EmbodimentError(f"{source}: {e}") from None


_FILE_KEYS = ("urdf", "mjcf", "dex_retargeting")


def _absolute_refs(node, base_dir: Path):
    """Relative file references made absolute (`levr:` and `package://` ones travel as they are)."""
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            if k in _FILE_KEYS and isinstance(v, str) and v != "arm" and not v.startswith(("levr:", "package://")):
                p = Path(v).expanduser()
                v = str(p if p.is_absolute() else (base_dir / p).resolve())
            out[k] = _absolute_refs(v, base_dir)
        return out
    if isinstance(node, list):
        return [_absolute_refs(v, base_dir) for v in node]
    return node


def _build(spec: Embodiment, base_dir: Path | None, label: str) -> Robot:
    a = spec.arm
    arm_urdf = U.load(U.resolve(a.urdf, base_dir))
    chain_joints = [j for j in arm_urdf.chain(a.base_link, a.flange_link) if arm_urdf.joints[j].kind != "fixed"]
    joints = tuple(a.joints) if a.joints else tuple(j for j in chain_joints if j not in arm_urdf.mimic)
    extra = [j for j in joints if j not in chain_joints]
    if extra:
        raise EmbodimentError(f"{label}: arm.joints names {extra[0]!r}, which is not between "
                              f"{a.base_link} and {a.flange_link}")
    if len(a.home_rad) != len(joints):
        raise EmbodimentError(f"{label}: arm.home_rad has {len(a.home_rad)} values for {len(joints)} arm joints")
    arm = Chain(arm_urdf, joints)
    arm_limits = _limits(arm_urdf, joints, a.limits, "arm.limits", label)
    home = np.asarray(a.home_rad, dtype=float)
    neutral = np.asarray(a.neutral_rad if a.neutral_rad is not None else a.home_rad, dtype=float)
    for key, q in (("arm.home_rad", home), ("arm.neutral_rad", neutral)):
        bad = np.flatnonzero((q < arm_limits.q_min) | (q > arm_limits.q_max))
        if bad.size:
            i = int(bad[0])
            raise EmbodimentError(f"{label}: {key}: {joints[i]} = {q[i]} is outside its limits "
                                  f"[{arm_limits.q_min[i]}, {arm_limits.q_max[i]}]")
    ee = spec.end_effector
    notes: list[str] = list(arm_urdf.missing_meshes and [f"{arm_urdf.path.name}: {len(arm_urdf.missing_meshes)} mesh file(s) absent (the sim draws primitives)"] or [])
    if isinstance(ee, NoEE):
        T_flange_tool = np.eye(4) if ee.frame is None else _frame_in_flange(arm, ee.frame, a.flange_link, home)
        empty = np.zeros(0)
        return Robot(spec, label, arm_urdf, None, arm, arm_limits, JointLimits((), empty, empty, empty, empty, empty),
                     home, neutral, empty, T_flange_tool, np.eye(4), notes=notes)
    same = ee.urdf == "arm"
    ee_urdf = arm_urdf if same else U.load(U.resolve(ee.urdf, base_dir))
    if ee_urdf.missing_meshes and not same:
        notes.append(f"{ee_urdf.path.name}: {len(ee_urdf.missing_meshes)} mesh file(s) absent (the sim draws primitives)")
    if same:
        T_flange_root = _frame_in_flange(arm, _spec_frame(ee.root_link), a.flange_link, home)
    else:
        if ee.root_link != ee_urdf.root:
            raise EmbodimentError(f"{label}: end_effector.root_link is {ee.root_link!r}, but {ee_urdf.path.name} "
                                  f"starts at {ee_urdf.root!r}")
        T_flange_root = pose(ee.mount.xyz_m, ee.mount.rpy_rad)
    movable = [j for j in ee_urdf.movable() if j not in ee_urdf.mimic and (not same or j not in arm_urdf.chain(arm_urdf.root, a.flange_link))]
    ee_joints = tuple(ee.joints) if ee.joints else tuple(movable)
    unknown = [j for j in ee_joints if j not in ee_urdf.joints]
    if unknown:
        raise EmbodimentError(f"{label}: end_effector.joints names {unknown[0]!r}, which {ee_urdf.path.name} lacks")
    locked = dict(zip(joints, home, strict=True)) if same else None
    ee_chain = Chain(ee_urdf, ee_joints, locked)
    ee_limits = _limits(ee_urdf, ee_joints, ee.limits, "end_effector.limits", label)
    at_root = ee.frame.link == ee.root_link and not any(ee.frame.pose.xyz_m) and not any(ee.frame.pose.rpy_rad)
    if at_root:
        T_root_F = np.eye(4)  # the root is the operator frame already (the XHand): nothing to compose
    elif same:
        T_root_F = np.linalg.inv(T_flange_root) @ _frame_in_flange(arm, ee.frame, a.flange_link, home)
    else:
        T_root_F = _frame_in(ee_chain, ee.frame, ee.root_link, np.zeros(len(ee_joints)))
    T_flange_tool = T_flange_root if at_root else T_flange_root @ T_root_F
    robot = Robot(spec, label, arm_urdf, ee_urdf, arm, arm_limits, ee_limits, home, neutral,
                  np.zeros(len(ee_joints)), T_flange_tool, T_flange_root, notes=notes)
    if isinstance(ee, HandEE):
        home_ee = np.asarray(ee.home_rad, dtype=float) if ee.home_rad is not None else np.clip(0.0, ee_limits.q_min, ee_limits.q_max)
        if home_ee.shape != (len(ee_joints),):
            raise EmbodimentError(f"{label}: end_effector.home_rad has {home_ee.size} values for {len(ee_joints)} hand joints")
        robot.home_ee = home_ee
        # The hand model's root is the chain's own root (the hand URDF's root, or the arm URDF's
        # root with the arm locked at home): F in that frame.
        if not same:
            T_chainroot_F = T_root_F  # the hand URDF's root is the chain's root
        else:
            T_chainroot_F = ee_chain.placement(home_ee, ee_chain.frame_id(ee.frame.link)) @ \
                pose(ee.frame.pose.xyz_m, ee.frame.pose.rpy_rad)
        robot.hand = HandModel(ee_chain, T_chainroot_F, _targets(ee, ee_chain, label), ee.hand_scale)
    elif isinstance(ee, GripperEE):
        closed = np.asarray(ee.closed_rad, dtype=float) if ee.closed_rad is not None else ee_limits.q_min.copy()
        if ee.open_rad is not None:
            opened = np.asarray(ee.open_rad, dtype=float)
        else:
            far = np.where(np.abs(ee_limits.q_max - closed) >= np.abs(ee_limits.q_min - closed), ee_limits.q_max, ee_limits.q_min)
            opened = far
        for key, v in (("closed_rad", closed), ("open_rad", opened)):
            if v.shape != (len(ee_joints),):
                raise EmbodimentError(f"{label}: end_effector.{key} has {v.size} values for {len(ee_joints)} gripper joints")
            if ((v < ee_limits.q_min - 1e-9) | (v > ee_limits.q_max + 1e-9)).any():
                raise EmbodimentError(f"{label}: end_effector.{key} is outside the gripper's limits")
        robot.gripper_open, robot.gripper_closed = opened, closed
        robot.home_ee = opened.copy()
    return robot


def _spec_frame(link: str):
    from levr_log.embodiment.spec import Frame

    return Frame(link=link)


def _frame_in_flange(arm: Chain, frame, flange: str, q_home: np.ndarray) -> np.ndarray:
    """A frame rigidly below the flange (in the arm's URDF), as a transform from the flange."""
    T_f = arm.placement(q_home, arm.frame_id(flange))
    T_l = arm.placement(q_home, arm.frame_id(frame.link))
    return np.linalg.inv(T_f) @ T_l @ pose(frame.pose.xyz_m, frame.pose.rpy_rad)


def _frame_in(chain: Chain, frame, root: str, q: np.ndarray) -> np.ndarray:
    T_r = chain.placement(q, chain.frame_id(root))
    T_l = chain.placement(q, chain.frame_id(frame.link))
    return np.linalg.inv(T_r) @ T_l @ pose(frame.pose.xyz_m, frame.pose.rpy_rad)


def _limits(urdf: U.Urdf, joints: tuple[str, ...], spec: LimitSpec, key: str, label: str) -> JointLimits:
    n = len(joints)

    def pick(values, default, what):
        if values is None:
            return np.asarray(default, dtype=float)
        if len(values) != n:
            raise EmbodimentError(f"{label}: {key}.{what} has {len(values)} values for {n} joints")
        return np.asarray(values, dtype=float)

    js = [urdf.joints[j] for j in joints]
    q_min = pick(spec.position_min_rad, [j.lower for j in js], "position_min_rad")
    q_max = pick(spec.position_max_rad, [j.upper for j in js], "position_max_rad")
    v = pick(spec.velocity_rad_s, [j.velocity for j in js], "velocity_rad_s")
    acc = pick(spec.acceleration_rad_s2, [spec.default_acceleration_rad_s2] * n, "acceleration_rad_s2")
    jerk = pick(spec.jerk_rad_s3, [spec.default_jerk_rad_s3] * n, "jerk_rad_s3")
    if not (q_min < q_max).all():
        raise EmbodimentError(f"{label}: {key}: a joint's lower position limit is not below its upper one")
    if not (v > 0).all():
        bad = joints[int(np.flatnonzero(~(v > 0))[0])]
        raise EmbodimentError(f"{label}: joint {bad} has no velocity limit in its URDF; give {key}.velocity_rad_s")
    return JointLimits(joints, q_min, q_max, v, acc, jerk)


def _targets(ee: HandEE, chain: Chain, label: str) -> HandTargets:
    r = ee.retargeting
    for link in (*r.fingertips, *(r.vectors.origin_links + r.vectors.task_links if r.vectors else ()),
                 *(r.positions.links if r.positions else ())):
        chain.frame_id(link)  # a UrdfError naming the missing link
    if r.type == "dexpilot":
        fingers = r.human_fingers or FINGERS[:len(r.fingertips)]
        return HandTargets("dexpilot", tuple(r.fingertips), tuple(MEDIAPIPE_TIP[f] for f in fingers))
    if r.type == "vector":
        v = r.vectors
        if not (len(v.origin_links) == len(v.task_links) == len(v.human_origin) == len(v.human_task) > 0):
            raise EmbodimentError(f"{label}: end_effector.retargeting.vectors: the four lists must have one entry per vector")
        return HandTargets("vector", origin_links=v.origin_links, task_links=v.task_links,
                           human_origin=v.human_origin, human_task=v.human_task)
    p = r.positions
    if not len(p.links) == len(p.human) > 0:
        raise EmbodimentError(f"{label}: end_effector.retargeting.positions: one human point per link")
    return HandTargets("position", tips=p.links, human_tips=p.human)


def _with_dex_retargeting(ee: dict, base_dir: Path | None, source: str) -> dict:
    """The hand section from a dex-retargeting config (dex-retargeting 0.5 keys)."""
    ref = ee["dex_retargeting"]
    try:
        path = U.resolve(str(ref), base_dir, "dex-retargeting config")
    except U.UrdfError as e:
        raise EmbodimentError(f"{source}: end_effector.dex_retargeting: {e}") from None
    doc = config.load_yaml(path.read_text(encoding="utf-8"), str(path), EmbodimentError)
    cfg = doc.get("retargeting", doc) if isinstance(doc, dict) else None
    if not isinstance(cfg, dict) or "type" not in cfg:
        raise EmbodimentError(f"{path}: is not a dex-retargeting config (no 'retargeting.type')")
    kind = str(cfg["type"]).lower()
    out = {k: v for k, v in ee.items() if k != "dex_retargeting"}
    out.setdefault("urdf", str((path.parent / cfg["urdf_path"]).resolve()) if "urdf_path" in cfg else ee.get("urdf"))
    wrist = cfg.get("wrist_link_name")
    if "frame" not in out and wrist:
        out["frame"] = {"link": wrist}
    if "joints" not in out and cfg.get("target_joint_names"):
        out["joints"] = list(cfg["target_joint_names"])
    if "hand_scale" not in out and "scaling_factor" in cfg:
        out["hand_scale"] = float(cfg["scaling_factor"])
    if kind == "dexpilot":
        out["retargeting"] = {"type": "dexpilot", "fingertips": list(cfg.get("finger_tip_link_names", []))}
    elif kind == "vector":
        out["retargeting"] = {"type": "vector", "vectors": {
            "origin_links": list(cfg["target_origin_link_names"]), "task_links": list(cfg["target_task_link_names"]),
            "human_origin": [int(x) for x in cfg["target_link_human_indices"][0]],
            "human_task": [int(x) for x in cfg["target_link_human_indices"][1]]}}
    elif kind == "position":
        out["retargeting"] = {"type": "position", "positions": {
            "links": list(cfg["target_link_names"]), "human": [int(x) for x in cfg["target_link_human_indices"]]}}
    else:
        raise EmbodimentError(f"{path}: retargeting.type {cfg['type']!r} is not vector, position or DexPilot")
    return out
