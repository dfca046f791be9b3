"""A user's own robot as data: a URDF written here (its meshes absent, as when a vendor package is
not installed), a hand with coupled (mimic) joints, one YAML — and every stage takes it. Broken
files are one sentence and a non-zero exit."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

from levr_log.embodiment import EmbodimentError, load_embodiment
from levr_log.embodiment.sim import scene_xml
from levr_log.log import SessionReader, topics
from levr_log.retarget import load_params
from levr_log.retarget.check import check_embodiment
from levr_log.retarget.ee.hand.hand import HandBranch
from tests.fixtures.sessions import build_session

MESH = '<visual><geometry><mesh filename="package://not_installed_description/meshes/{0}.stl"/></geometry></visual>'


def _link(name, mass=1.0, mesh=True):
    return (f'<link name="{name}">{MESH.format(name) if mesh else ""}<inertial><mass value="{mass}"/>'
            f'<inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>')


def _joint(name, parent, child, xyz, axis, lo=-3.0, hi=3.0, kind="revolute", mimic=None):
    m = f'<mimic joint="{mimic[0]}" multiplier="{mimic[1]}" offset="0"/>' if mimic else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="{lo}" upper="{hi}" effort="50" velocity="2"/>{m}</joint>')


ARM = "<robot name='toy_arm'>" + "".join(_link(n) for n in ("base", "l1", "l2", "l3", "l4", "l5", "flange")) + "".join([
    _joint("j1", "base", "l1", "0 0 0.1", "0 0 1"),
    _joint("j2", "l1", "l2", "0 0 0.05", "0 1 0"),
    _joint("j3", "l2", "l3", "0 0 0.3", "0 1 0"),
    _joint("j4", "l3", "l4", "0 0 0.3", "0 0 1"),  # a roll–pitch–roll wrist
    _joint("j5", "l4", "l5", "0 0 0.08", "0 1 0"),
    _joint("j6", "l5", "flange", "0 0 0.08", "0 0 1"),
]) + "</robot>"

# palm axes are MANO's: x out of the palm, y to the thumb, z along the fingers; distal joints mimic
HAND = "<robot name='toy_hand'>" + "".join(_link(n, 0.05) for n in ("palm", "t1", "t2", "i1", "i2")) + \
    "".join(_link(n, 0.001, mesh=False) for n in ("thumb_tip", "index_tip")) + "".join([
        _joint("thumb_j1", "palm", "t1", "0.01 0.04 0.04", "-1 0 0", 0.0, 1.4),
        _joint("thumb_j2", "t1", "t2", "0 0.04 0", "-1 0 0", 0.0, 1.4, mimic=("thumb_j1", 0.8)),
        _joint("thumb_tipj", "t2", "thumb_tip", "0 0.03 0", "1 0 0", kind="fixed"),
        _joint("index_j1", "palm", "i1", "0 0 0.09", "0 1 0", 0.0, 1.5),
        _joint("index_j2", "i1", "i2", "0 0 0.045", "0 1 0", 0.0, 1.5, mimic=("index_j1", 0.8)),
        _joint("index_tipj", "i2", "index_tip", "0 0 0.03", "1 0 0", kind="fixed"),
    ]) + "</robot>"

YAML = """\
version: 1
name: toy_arm_hand
description: a 6-joint arm and a two-finger hand with coupled joints, written by a test
robot_type: toy_arm_hand
arm:
  urdf: toy_arm.urdf
  base_link: base
  flange_link: flange
  home_rad: [0.0, 0.4, 1.2, 0.0, 1.0, 0.0]
  ik: {type: numeric}
end_effector:
  kind: hand
  urdf: toy_hand.urdf
  root_link: palm
  mount: {xyz_m: [0, 0, 0.01], rpy_rad: [0, 0, 0]}
  frame: {link: palm}
  retargeting:
    type: dexpilot
    fingertips: [thumb_tip, index_tip]
    human_fingers: [thumb, index]
"""


@pytest.fixture
def user_files(tmp_path):
    (tmp_path / "toy_arm.urdf").write_text(ARM)
    (tmp_path / "toy_hand.urdf").write_text(HAND)
    (tmp_path / "toy.yaml").write_text(YAML)
    return tmp_path


def test_a_user_embodiment_loads_checks_and_simulates_without_its_meshes(user_files):
    robot = load_embodiment(user_files / "toy.yaml")
    assert robot.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6", "thumb_j1", "index_j1")  # mimics are not actions
    assert any("absent" in n for n in robot.notes)
    rep = check_embodiment(robot, samples=30)
    assert rep.ok, "\n".join(f"{i.name}: {i.detail}" for i in rep.items if not i.ok)
    model = mujoco.MjModel.from_xml_string(scene_xml(robot))
    assert (model.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER).sum() >= 6  # primitives where the meshes were
    assert model.neq >= 2  # the coupled joints are MuJoCo equalities


def test_coupled_joints_enter_the_hand_jacobian(user_files):
    robot = load_embodiment(user_files / "toy.yaml")
    m = HandBranch(load_params("default").hand, "right", robot).model
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = m.lower + (m.upper - m.lower) * rng.random(m.nq)
        P, J = m.tips_and_jacobians(q)
        eps = 1e-7
        Jn = np.stack([(m.tips(q + eps * np.eye(m.nq)[k]) - P) / eps for k in range(m.nq)], axis=-1)
        assert np.abs(J - Jn).max() < 1e-5
    # the index tip moves in x and z as its one driven joint (and its follower) bend
    assert np.abs(J[1, [0, 2], m.joint_names.index("index_j1")]).max() > 0.01


def test_a_session_retargets_onto_the_user_embodiment(user_files, tmp_path):
    session = build_session(tmp_path / "s.mcap", seconds=3.0, hands=("right",), cameras=())
    out = tmp_path / "out" / "s.retarget.toy_arm_hand.mcap"  # <stem>.retarget.<embodiment>.mcap
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "retarget", str(session), "--embodiment",
                        str(user_files / "toy.yaml"), "--out", str(out.parent)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert out.is_file(), r.stdout
    with SessionReader([out]) as rd:
        arm = [m.msg for m in rd.messages([topics.RETARGET_ARM])]
        hand = [m.msg for m in rd.messages([topics.RETARGET_HAND])]
    assert len(arm) > 150 and list(arm[-1].names) == ["j1", "j2", "j3", "j4", "j5", "j6"]
    assert list(hand[-1].names) == ["thumb_j1", "index_j1"]
    q = np.array([a.position for a in arm])
    assert np.isfinite(q).all() and np.abs(np.diff(q, axis=0)).max() < 0.2
    assert sum(a.hold != 0 for a in arm) < len(arm) / 10


BROKEN = [
    ("arm:\n  urdf: toy_arm.urdf", "arm:\n  urdf: missing_arm.urdf", "missing_arm.urdf"),
    ("  home_rad: [0.0, 0.4, 1.2, 0.0, 1.0, 0.0]", "  home_rad: [0.0, 0.5]", "home_rad"),
    ("  home_rad:", "  hom_rad: [0, 0, 0, 0, 0, 0]\n  home_rad:", "hom_rad"),
    ("fingertips: [thumb_tip, index_tip]", "fingertips: [thumb_tip, middle_tip]", "middle_tip"),
    ("  flange_link: flange", "  flange_link: wrist9", "wrist9"),
    ("  ik: {type: numeric}", "  ik: {type: analytic}", "ik"),
    ("version: 1", "version: 1\n  bad: [", "toy.yaml"),
    ("  home_rad: [0.0, 0.4, 1.2, 0.0, 1.0, 0.0]", "  home_rad: [0.0, 0.4, 1.2, 0.0, 1.0, 9.0]", "outside"),
]


@pytest.mark.parametrize("old,new,says", BROKEN, ids=[b[2] for b in BROKEN])
def test_a_broken_embodiment_is_one_sentence(user_files, old, new, says):
    text = YAML.replace(old, new, 1)
    assert text != YAML
    (user_files / "toy.yaml").write_text(text)
    with pytest.raises(EmbodimentError) as e:
        load_embodiment(user_files / "toy.yaml")
    msg = str(e.value)
    assert says in msg and "\n" not in msg.strip(), msg


def test_the_cli_says_a_broken_file_in_one_line(user_files):
    (user_files / "toy.yaml").write_text(YAML.replace("toy_hand.urdf", "nowhere.urdf"))
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "embodiments", "check", str(user_files / "toy.yaml")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("levr: ") and "nowhere.urdf" in lines[0]


def test_the_cli_lists_and_checks(user_files):
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "embodiments"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and all(n in r.stdout for n in ("franka_xhand", "ur5_allegro", "so101"))
    r = subprocess.run([sys.executable, "-m", "levr_log.cli", "embodiments", "check", str(user_files / "toy.yaml"),
                        "--samples", "20"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "every check passed" in r.stdout and textwrap.dedent(r.stdout).count("ok") >= 7
