"""The MuJoCo scene of an embodiment: an authored MJCF (`sim.mjcf`, the Franka + XHand), or the
orange-cube scene built around the robot's URDFs.

Built with MuJoCo's own URDF import and `MjSpec` — no MJCF text is written by hand:
- the composite URDF (arm + end effector at its mount) is imported with every link kept as a body
  (`fusestatic` off), mimic joints become MuJoCo's joint equalities;
- meshes MuJoCo cannot read (COLLADA) or that are absent are dropped, and a link left without any
  geometry gets primitives instead: a cylinder to each child joint (or a small sphere), so the robot
  is visible and collides where a URDF ships no usable meshes;
- position actuators on the driven joints (gains from the embodiment's `sim` section, else from the
  URDF efforts), gravity compensation on every robot body;
- the table, the bin and the free cube where the embodiment says (within its reach), the scene's
  overhead and third-person cameras, a wrist camera on the end effector, a `home` keyframe.
The returned MJCF text is self-contained (absolute mesh paths), so a sim server can send it to a
renderer in another process (`SIM_SCENE`) and a session can keep it.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from levr_log.embodiment.model import Robot
from levr_log.embodiment.spec import Drive
from levr_log.embodiment.urdf import UrdfError, resolve

READABLE_MESHES = (".stl", ".obj", ".msh")
CAMERA_W, CAMERA_H = 320, 240
CUBE_MASS_KG = 0.07
TABLE_Y_M = (-0.6, 0.6)
TABLE_THICKNESS_M = 0.04
TABLE_HEIGHT_M = 0.75
BIN_INNER_M, BIN_WALL_M = 0.16, 0.01
_PRIMITIVE_R_M = 0.025


_BUILT: dict[str, str] = {}  # embodiment hash → its built scene (building takes a fraction of a second)


def scene_xml(robot: Robot) -> str:
    """The MJCF text of the robot's sim scene (authored, or built from its URDFs)."""
    if robot.spec.sim.mjcf:
        return resolve(robot.spec.sim.mjcf, what="MJCF").read_text(encoding="utf-8")
    if robot.hash not in _BUILT:
        _BUILT[robot.hash] = _build_scene(robot)
    return _BUILT[robot.hash]


def _urdf_for_mujoco(robot: Robot) -> str:
    """The composite URDF with what MuJoCo cannot load removed and primitives where links are bare."""
    root = ET.fromstring(robot.urdf_text())
    children: dict[str, list[np.ndarray]] = {}
    for j in root.findall("joint"):
        o = j.find("origin")
        xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
        children.setdefault(j.find("parent").get("link"), []).append(xyz)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                mesh = el.find("geometry/mesh")
                if mesh is not None:
                    f = mesh.get("filename", "")
                    if not f.lower().endswith(READABLE_MESHES) or not _exists(f):
                        link.remove(el)
        # MuJoCo's importer keeps collisions as contacting geoms; visuals are discarded below.
        for el in link.findall("visual"):
            link.remove(el)
        if link.find("collision") is None and link.find("inertial") is not None:
            for xyz in children.get(link.get("name"), []):
                length = float(np.linalg.norm(xyz))
                if length < 1e-3:
                    continue
                _add_cylinder(link, xyz, length)
    ext = ET.Element("mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true", strippath="false",
                  balanceinertia="true", autolimits="true")
    root.insert(0, ext)
    return ET.tostring(root, encoding="unicode")


def read_stl(path: str) -> np.ndarray | None:
    """The triangles [m, 3, 3] of a binary STL (metres as written); None for ASCII STL."""
    raw = Path(path).read_bytes()
    if len(raw) < 84:
        return None
    n = int(np.frombuffer(raw, np.uint32, 1, 80)[0])
    if len(raw) != 84 + 50 * n:
        return None  # ASCII (or damaged): MuJoCo reads it itself
    rec = np.frombuffer(raw, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
    return rec["v"].astype(np.float64)


def decimate(tri: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: the corners of triangles [m, 3, 3] merged on a grid coarse enough for
    `max_faces`, degenerate and repeated faces dropped → (vertices, faces). Deterministic; shapes
    stay recognisable at camera resolution."""
    v = tri.reshape(-1, 3)
    lo = v.min(axis=0)
    cell = (float(np.ptp(v, axis=0).max()) or 1.0) / 400
    while True:
        k = np.floor((v - lo) / cell).astype(np.int64)
        key = (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]  # < 2²¹ cells a side: one int per cell
        _, cluster = np.unique(key, return_inverse=True)
        g = cluster.reshape(-1, 3)
        g = g[(g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])]
        g = np.unique(g, axis=0)
        if len(g) <= max_faces:
            break
        cell *= 1.5
    n = int(cluster.max()) + 1
    centers = np.zeros((n, 3))
    np.add.at(centers, cluster, v)
    centers /= np.bincount(cluster, minlength=n)[:, None]
    used, faces = np.unique(g, return_inverse=True)
    return centers[used], faces.reshape(-1, 3)


MAX_MESH_FACES = 1000  # per mesh: a vendor's CAD export can have 100k+, and offscreen rendering pays per face


def _lighten_meshes(spec: mujoco.MjSpec) -> None:
    """Meshes heavier than MAX_MESH_FACES are decimated and inlined (the scene text stays
    self-contained): SO-101's 320k faces rendered at 62 ms a 320×240 view."""
    for mesh in spec.meshes:
        if not mesh.file.lower().endswith(".stl") or not _exists(mesh.file):
            continue
        tri = read_stl(mesh.file)
        if tri is None or len(tri) <= MAX_MESH_FACES:
            continue
        v, f = decimate(tri, MAX_MESH_FACES)
        mesh.file = ""
        mesh.uservert = v.ravel().tolist()
        mesh.userface = f.ravel().astype(int).tolist()


def _exists(path: str) -> bool:
    from pathlib import Path

    return Path(path).is_file()


def _add_cylinder(link: ET.Element, xyz: np.ndarray, length: float) -> None:
    """A cylinder from the link origin to a child joint, along xyz (URDF cylinders point along z)."""
    u = xyz / length
    pitch = math.atan2(math.hypot(u[0], u[1]), u[2])
    yaw = math.atan2(u[1], u[0]) if math.hypot(u[0], u[1]) > 1e-12 else 0.0
    c = ET.SubElement(link, "collision")
    mid = xyz / 2
    ET.SubElement(c, "origin", xyz=" ".join(f"{v:.6g}" for v in mid), rpy=f"0 {pitch:.9g} {yaw:.9g}")
    g = ET.SubElement(c, "geometry")
    ET.SubElement(g, "cylinder", radius=f"{_PRIMITIVE_R_M * min(1.0, max(0.3, length / 0.3)):.4g}",
                  length=f"{length:.6g}")


def _default_drive(effort: float, arm: bool) -> Drive:
    if arm:
        kp = 25.0 * max(effort, 4.0)
        return Drive(kp=kp, kv=0.05 * kp, damping=1.0, armature=0.1)
    kp = 2.0 * max(min(effort, 5.0), 0.5)
    return Drive(kp=kp, kv=0.03 * kp, damping=0.02, armature=0.002)


def _build_scene(robot: Robot) -> str:
    try:
        spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(robot))
    except (ValueError, mujoco.FatalError) as e:
        raise UrdfError(f"{robot.name}: MuJoCo cannot import its URDF ({str(e).splitlines()[0][:160]})") from None
    _lighten_meshes(spec)
    # The URDF import keeps one geom per link shape (collision) and would delete every material and
    # texture at compile time, the scene's floor and sky with them.
    spec.compiler.discardvisual = False
    sim = robot.spec.sim
    spec.compiler.balanceinertia = True  # vendor inertias are not always physical
    spec.modelname = f"levr_{robot.name}"
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.visual.global_.offwidth = 2 * CAMERA_W
    spec.visual.global_.offheight = 2 * CAMERA_H
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 2048  # as the authored scene: 4096 doubles the cost of a 320×240 view
    spec.visual.quality.numslices = 12
    spec.visual.quality.numstacks = 8
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    for b in spec.bodies:
        if b.name != "world":
            b.gravcomp = 1.0
    for geom in spec.geoms:  # robot geoms collide with the world and objects, not with each other
        geom.contype, geom.conaffinity = 2, 1
        geom.rgba = [0.85, 0.85, 0.88, 1.0]
        geom.condim = 4
        geom.friction = [1.2, 0.02, 0.0001]
    joints = {j.name: j for j in spec.joints}
    urdf_joints = {**robot.arm_urdf.joints, **(robot.ee_urdf.joints if robot.ee_urdf else {})}
    groups = ((robot.arm_joints, sim.arm_drives, True, robot.arm_limits),
              (robot.ee_joints, sim.ee_drives, False, robot.ee_limits))
    for names, drives, is_arm, lim in groups:
        if drives is not None and len(drives) != len(names):
            raise UrdfError(f"{robot.name}: sim.{'arm' if is_arm else 'ee'}_drives has {len(drives)} entries for "
                            f"{len(names)} joints")
        for k, n in enumerate(names):
            if n not in joints:
                raise UrdfError(f"{robot.name}: MuJoCo's import has no joint {n!r}")
            d = drives[k] if drives is not None else _default_drive(urdf_joints[n].effort, is_arm)
            j = joints[n]
            j.damping[0] = d.damping
            j.armature = d.armature
            j.range = [float(lim.q_min[k]), float(lim.q_max[k])]
            a = spec.add_actuator()
            a.name = n
            a.target = n
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.set_to_position(kp=d.kp, kv=d.kv)
            a.ctrlrange = [float(lim.q_min[k]), float(lim.q_max[k])]
            effort = urdf_joints[n].effort
            if effort > 0:
                a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
                a.forcerange = [-effort, effort]
    _add_sites(spec, robot)
    _add_scene(spec, robot)
    try:
        model = spec.compile()
    except ValueError as e:
        raise UrdfError(f"{robot.name}: its MuJoCo scene does not compile ({str(e).splitlines()[0][:160]})") from None
    key = spec.add_key()
    key.name = "home"
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for names, values in ((robot.arm_joints, robot.home_arm), (robot.ee_joints, robot.home_ee)):
        for n, v in zip(names, values, strict=True):
            qpos[model.jnt_qposadr[model.joint(n).id]] = v
            ctrl[model.actuator(n).id] = v
    for m in robot.ee_urdf.mimic.values() if robot.ee_urdf else ():
        if m.leader in robot.ee_joints and model.joint(m.joint).id >= 0:
            lead = robot.home_ee[robot.ee_joints.index(m.leader)]
            qpos[model.jnt_qposadr[model.joint(m.joint).id]] = m.multiplier * lead + m.offset
    key.qpos = qpos.tolist()
    key.ctrl = ctrl.tolist()
    spec.compile()
    # MjSpec does not write the compiler flags it applied; the saved scene must load the same way.
    xml = re.sub(r"<compiler ", '<compiler balanceinertia="true" autolimits="true" ', spec.to_xml(), count=1)
    return _full_precision(xml, spec)


def _full_precision(xml: str, spec: mujoco.MjSpec) -> str:
    """MjSpec writes 6 significant digits, which puts a 7-joint chain's tool ~1 µm off its URDF;
    the kinematic attributes are written again at full precision."""
    root = ET.fromstring(xml)
    f = lambda v: " ".join(repr(float(x)) for x in v)  # noqa: E731
    for tag, get, attrs in (("body", spec.body, ("pos", "quat")), ("joint", spec.joint, ("pos", "axis")),
                            ("site", spec.site, ("pos", "quat"))):
        for e in root.iter(tag):
            name = e.get("name")
            src = get(name) if name else None
            if src is None:
                continue
            for a in attrs:
                if e.get(a) is not None:
                    e.set(a, f(getattr(src, a)))
    return ET.tostring(root, encoding="unicode")


def _add_sites(spec: mujoco.MjSpec, robot: Robot) -> None:
    """A site at the tool frame (the operator frame F) and at each hand target link."""
    ee = robot.spec.end_effector
    frame = getattr(ee, "frame", None)
    if frame is not None:
        body = spec.body(frame.link)
        if body is not None:
            s = body.add_site()
            s.name = "levr_tool"
            s.pos = list(frame.pose.xyz_m)
            s.quat = _rpy_quat(frame.pose.rpy_rad).tolist()
            s.size = [0.004, 0.004, 0.004]
            s.group = 4
    if robot.hand is not None:
        for link in robot.hand.targets.tips:
            body = spec.body(link)
            if body is not None:
                s = body.add_site()
                s.name = link
                s.size = [0.004, 0.004, 0.004]
                s.group = 4


def _add_scene(spec: mujoco.MjSpec, robot: Robot) -> None:
    sim = robot.spec.sim
    w = spec.worldbody
    tex = spec.add_texture()
    tex.name, tex.type, tex.builtin = "floor", mujoco.mjtTexture.mjTEXTURE_2D, mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    tex.rgb1, tex.rgb2, tex.width, tex.height = [0.32, 0.33, 0.35], [0.26, 0.27, 0.29], 256, 256
    sky = spec.add_texture()
    sky.name, sky.type, sky.builtin = "sky", mujoco.mjtTexture.mjTEXTURE_SKYBOX, mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1, sky.rgb2, sky.width, sky.height = [0.55, 0.65, 0.8], [0.1, 0.1, 0.15], 256, 256
    mat = spec.add_material()
    mat.name = "floor"
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    mat.texrepeat = [6, 6]
    floor = w.add_geom()
    floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [3, 3, 0.05]
    floor.pos, floor.material = [0, 0, -TABLE_HEIGHT_M], "floor"
    for name, pos, d in (("key", [0.6, 0.4, 2.0], [-0.1, -0.2, -1]), ("fill", [-0.8, -1.0, 1.5], [0.5, 0.6, -0.6])):
        li = w.add_light()
        li.name, li.pos, li.dir = name, pos, d
        li.diffuse = [0.55, 0.55, 0.55] if name == "key" else [0.3, 0.3, 0.3]
        li.castshadow = False
    x0, x1 = sim.table_x_m
    y0, y1 = TABLE_Y_M
    _box(w, "table_top", (x0, y0, -TABLE_THICKNESS_M), (x1, y1, 0.0), [0.62, 0.5, 0.38, 1])
    _box(w, "pedestal", (-0.14, -0.14, -TABLE_HEIGHT_M), (0.14, 0.14, -0.001), [0.3, 0.3, 0.32, 1])
    bx, by = sim.bin_xy_m
    binb = w.add_body()
    binb.name, binb.pos = "bin", [bx, by, 0.0]
    a, t, h = BIN_INNER_M / 2, BIN_WALL_M, sim.bin_height_m
    blue = [0.1, 0.3, 0.85, 1]
    _box(binb, "bin_floor", (-a - t, -a - t, 0.0), (a + t, a + t, t), blue)
    _box(binb, "bin_wall_px", (a, -a - t, t), (a + t, a + t, h), blue)
    _box(binb, "bin_wall_nx", (-a - t, -a - t, t), (-a, a + t, h), blue)
    _box(binb, "bin_wall_py", (-a, a, t), (a, a + t, h), blue)
    _box(binb, "bin_wall_ny", (-a, -a - t, t), (a, -a, h), blue)
    cx, cy = sim.cube_xy_m
    half = sim.cube_edge_m / 2
    cube = w.add_body()
    cube.name, cube.pos = "cube", [cx, cy, half]
    fj = cube.add_freejoint()
    fj.name = "cube"
    cg = cube.add_geom()
    cg.name, cg.type, cg.size = "cube", mujoco.mjtGeom.mjGEOM_BOX, [half, half, half]
    cg.mass, cg.rgba, cg.condim = CUBE_MASS_KG, [1, 0.42, 0, 1], 4
    cg.friction = [1, 0.02, 0.0001]
    cg.contype, cg.conaffinity = 1, 3
    mid = np.array([(x0 + x1) / 2 if sim.table_x_m != (0.15, 0.95) else 0.45, 0.0, 0.0])
    top = max(0.9, 1.5 * max(abs(cx), abs(bx)) + 0.3)
    _camera(w, "overhead", [float(mid[0]), 0.0, top], [float(mid[0]), 0.0, 0.0], [1, 0, 0], 58)
    pos, target = sim.third_person_camera or ((1.35, 0.95, 0.85), (0.35, 0.0, 0.2))
    _camera(w, "third_person", list(pos), list(target), [0, 0, 1], 45)
    wc = sim.wrist_camera
    ee = robot.spec.end_effector
    frame = getattr(ee, "frame", None)
    if wc is not None:
        body = spec.body(wc.link)
        if body is None:
            raise UrdfError(f"{robot.name}: sim.wrist_camera.link {wc.link!r} is not a body of its scene")
        _camera(body, "wrist", list(wc.pos_m), list(wc.target_m), list(wc.up), wc.fovy_deg)
    elif frame is not None and spec.body(frame.link) is not None:
        # In the operator frame (x out of the palm, y thumb, z fingers): in front of the palm at the
        # wrist, looking along the fingers, image up towards the thumb — as on the Franka + XHand.
        R = _rpy_matrix(frame.pose.rpy_rad)
        o = np.array(frame.pose.xyz_m)
        _camera(spec.body(frame.link), "wrist", (o + R @ [0.09, 0, -0.02]).tolist(),
                (o + R @ [0.02, 0, 0.17]).tolist(), (R @ [0, 1, 0]).tolist(), 70)


def _box(parent, name, lo, hi, rgba) -> None:
    g = parent.add_geom()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    g.name, g.type = name, mujoco.mjtGeom.mjGEOM_BOX
    g.pos, g.size, g.rgba = ((lo + hi) / 2).tolist(), ((hi - lo) / 2).tolist(), list(rgba)
    g.contype, g.conaffinity = 1, 3


def _camera(parent, name, pos, target, up, fovy) -> None:
    f = np.asarray(target, float) - np.asarray(pos, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, np.asarray(up, float))
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    c = parent.add_camera()
    c.name, c.pos, c.fovy = name, list(pos), float(fovy)
    c.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    c.alt.xyaxes = [*x.tolist(), *y.tolist()]
    c.resolution = [CAMERA_W, CAMERA_H]


def _rpy_matrix(rpy) -> np.ndarray:
    from levr_log.models.description import rpy_to_matrix

    return rpy_to_matrix(tuple(float(v) for v in rpy))


def _rpy_quat(rpy) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(_rpy_matrix(rpy)).as_quat()
    return np.array([w, x, y, z])
