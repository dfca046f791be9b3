"""`levr demo`: the whole chain on the embedded default, with no hardware.

sim robot server ─┐
stand-in Quest ───┴─▶ levr teleop (sim state for 3 cameras) ─▶ session.mcap
    ─▶ levr render (frames on simulation time) ─▶ session.cameras.mcap
    ─▶ levr export (LeRobot v3.0) ─▶ dataset/, reloaded with LeRobotDataset
    ─▶ levr retarget --compare (two parameter sets)  ─▶ retargeted/*.mcap + metric table
    ─▶ levr replay --to mujoco --render ─▶ replay.mp4 (+ replay.mcap)
    ─▶ levr view --save / levr report ─▶ session.rrd, report.html

Each step is the real `levr` command in a child process — exactly what a user would type, so the
demo proves the commands, and every artefact comes with the one line that opens it. Child
processes are stopped on every exit path (Ctrl-C included). Nothing in it depends on the
machine's speed: the cameras are drawn from the logged sim state, one frame per 1/30 s of
simulated time, so a busy machine gets the same dataset, only later.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from levr_log.errors import UserError

MARKER = ".levr-demo"
TASK = "pick the orange cube and put it in the blue bin"
PARAMS = ("xhand_franka_v3", "xhand_franka")
REPO_ID = "local/levr_demo"


@dataclass(frozen=True)
class Artefact:
    what: str
    path: Path
    look: str  # the one-line command that opens it


def _levr() -> list[str]:
    return [sys.executable, "-m", "levr_log.cli"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("HF_HUB_OFFLINE", "1")
    env.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, proc: subprocess.Popen, what: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise UserError(f"{what} exited (code {proc.returncode}) before it was ready; see its log")
        with contextlib.suppress(OSError):
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        time.sleep(0.25)
    raise UserError(f"{what} was not listening on port {port} after {timeout_s:.0f} s")


class _Children:
    """Background processes of the demo; all are stopped on exit.

    SIGTERM, not SIGINT: a shell without job control starts background commands with SIGINT
    ignored, and children inherit that; levr maps SIGTERM to a clean stop everywhere.
    """

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "w")  # noqa: SIM115 — the child owns it until it exits
        proc = subprocess.Popen([*_levr(), *args], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=_env(), start_new_session=True)
        self.procs.append((name, proc))
        return proc

    def stop_all(self) -> None:
        for _, proc in reversed(self.procs):
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGTERM)
        for _, proc in reversed(self.procs):
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def _prepare(out: Path) -> None:
    if out.exists():
        if not (out / MARKER).exists():
            if any(out.iterdir()):
                raise UserError(f"{out} exists and was not made by `levr demo`; choose another --out")
        else:
            shutil.rmtree(out)  # a previous demo run: start clean so every artefact is from this one
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("made by levr demo; `levr demo` replaces this folder\n")


def _step(title: str) -> None:
    from levr_log.ui import console

    console.rule(f"[bold]{title}")


def _run(args: list[str], log: Path | None = None, *, check: bool = True) -> subprocess.CompletedProcess:
    """A foreground levr command; its output shows (it is the demo), failures stop the demo."""
    from levr_log.ui import console

    console.print(f"$ levr {' '.join(args)}", style="dim", soft_wrap=True)
    res = subprocess.run([*_levr(), *args], env=_env(), stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if log is not None:
        log.write_text(res.stdout)
    sys.stdout.write(res.stdout)
    sys.stdout.flush()
    if check and res.returncode != 0:
        raise UserError(f"the demo step `levr {args[0]}` failed (exit {res.returncode}); its output is above")
    return res


HOLD_S = 5.0  # how long the stand-in Quest holds its last pose after the motion


def _live(out: Path, session: Path, seconds: float, children: _Children) -> None:
    """Sim robot server + stand-in Quest → `levr teleop` for `seconds`, stopped like an operator would."""
    from levr_log.ui import console

    logs = out / "logs"
    robot_port, quest_port = _free_port(), _free_port()
    server = children.start("serve-robot", ["serve-robot", "--backend", "sim", "--port", str(robot_port),
                                            "--log", str(out / "robot_server.mcap")])
    _wait_port(robot_port, server, "levr serve-robot")
    teleop = children.start("teleop", [
        "teleop", "--out", str(session), "--robot", f"127.0.0.1:{robot_port}", "--sim-cameras",
        "--task", TASK, "--tcp-port", str(quest_port), "--udp-port", "-1",
        "--no-key-clutch",
    ])
    _wait_port(quest_port, teleop, "levr teleop")
    console.print(f"robot server on 127.0.0.1:{robot_port}, teleop listening on {quest_port}; "
                  f"streaming {seconds:g} s of the orange-cube motion…")
    # The stand-in streams on past the motion (holding its last pose) and the recording stops while it still
    # does, as an operator stops it with the headset on: the session's last action then lies next to its
    # end however late a busy machine delivers the stop, where stopping after the stream had ended left a
    # gap that grew with the machine's load (export refuses an action track ending > 1 s early).
    quest = children.start("sim-quest", ["sim-quest", "--motion", "pick_cube", "--duration", f"{seconds + HOLD_S:g}",
                                         "--port", str(quest_port)])
    try:
        quest.wait(seconds + 0.5)  # the motion, and its last frames reaching the robot
    except subprocess.TimeoutExpired:
        pass
    os.killpg(teleop.pid, signal.SIGTERM)  # stop as an operator would (Ctrl-C)
    teleop.wait(60)
    sys.stdout.write((logs / "teleop.log").read_text())
    if teleop.returncode != 0:
        raise UserError(f"levr teleop failed (exit {teleop.returncode}); see {logs / 'teleop.log'}")
    children.stop_all()


def run_demo(out: Path, seconds: float | None = None) -> list[Artefact]:
    """Run the chain for `seconds` of live teleop (default: the stand-in's whole pick); returns the
    artefacts (each checked to exist)."""
    from levr_log.capture.sim_quest.motion import MOTIONS
    from levr_log.ui import console

    if seconds is None:
        seconds = MOTIONS["pick_cube"]().duration_s

    if seconds < 3:
        raise UserError("--seconds must be at least 3")
    out = out.resolve()
    _prepare(out)
    logs = out / "logs"
    session = out / "session.mcap"
    children = _Children(logs)
    t0 = time.monotonic()
    try:
        dataset = out / "dataset"
        _step("1/7 sim robot server + stand-in Quest → levr teleop (live, recorded with the sim's state)")
        _live(out, session, seconds, children)
        console.print(_verdict(session))
        _step("2/7 draw the three cameras from the logged sim state, one frame per 1/30 s of sim time")
        cameras = out / "session.cameras.mcap"
        _run(["render", str(session)], logs / "render.log")
        _step("3/7 export a LeRobot v3.0 dataset (the live actions, the rendered frames), then reload it")
        _run(["export", str(session), "--cameras", str(cameras), "--repo-id", REPO_ID, "--root", str(dataset)],
             logs / "export.log")
        console.print(_reload(dataset))

        _step(f"4/7 re-retarget offline: the default set ({PARAMS[0]}) beside {PARAMS[1]}, the reference it replaced")
        derived = out / "retargeted"
        _run(["retarget", str(session), "--compare", *PARAMS, "--out", str(derived)], logs / "retarget.log")
        followed = _derived_for(derived, PARAMS[0])

        _step(f"5/7 replay the {PARAMS[0]} actions into MuJoCo, rendering the three cameras")
        video = out / "replay.mp4"
        _run(["replay", str(session), "--retargeted", str(followed), "--to", "mujoco", "--render", str(video),
              "--log", str(out / "replay.mcap")], logs / "replay.log")

        _step("6/7 a Rerun recording of the session, its cameras and both retargeting runs")
        rrd = out / "session.rrd"
        _run(["view", str(session), str(cameras), *sorted(str(p) for p in derived.glob("*.mcap")), "--save", str(rrd)],
             logs / "view.log")

        _step("7/7 the HTML report a lab reads to decide whether to keep a demonstration")
        html = out / "report.html"
        _run(["report", str(session), str(cameras), "--out", str(html)], logs / "report.log")
    finally:
        children.stop_all()

    arts = [
        Artefact("live session (raw VR, cameras, 1 kHz robot state, commands)", session, f"levr info {session}"),
        Artefact("robot server's own 1 kHz log", out / "robot_server.mcap", f"levr info {out / 'robot_server.mcap'}"),
        Artefact("camera frames drawn from the sim state", cameras, f"levr info {cameras}"),
        Artefact(f"offline retargeting ({' vs '.join(PARAMS)})", derived, f"levr info {derived}/*.mcap"),
        Artefact("LeRobot v3.0 dataset", dataset,
                 f"python -c \"from lerobot.datasets import LeRobotDataset as D; "
                 f"print(D('{REPO_ID}', root='{dataset}', video_backend='pyav'))\""),
        Artefact("MuJoCo replay video (3 cameras)", video, f"ffplay {video}  (or any video player)"),
        Artefact("replay logged as a session", out / "replay.mcap", f"levr info {out / 'replay.mcap'}"),
        Artefact("Rerun recording", rrd, f"rerun {rrd}"),
        Artefact("HTML report", html, f"xdg-open {html}  (or any browser)"),
    ]
    missing = [a.path for a in arts if not a.path.exists()]
    if missing:
        raise UserError(f"the demo finished but did not produce {', '.join(map(str, missing))}")
    _step(f"done in {time.monotonic() - t0:.0f} s — artefacts in {out}")
    for a in arts:
        console.print(f"[bold]{a.what}[/bold]\n  {a.path}\n  look: {a.look}", soft_wrap=True)
    return arts


def _verdict(session: Path) -> str:
    """What the scene said of the attempt (live there is no time limit: no verdict is possible)."""
    from levr_log.log import LogFile, topics
    from levr_log.log.pb import levr_pb2 as pb

    with LogFile(session) as lf:
        for m in lf.messages([topics.SESSION_EVENTS]):
            if m.msg.kind in (pb.SessionEvent.SUCCESS, pb.SessionEvent.FAILURE):
                kind = pb.SessionEvent.Kind.Name(m.msg.kind)
                return f"the simulation judged the attempt: {kind} ({m.msg.text}, {(m.log_time_ns - lf.start_ns) / 1e9:.1f} s in)"
    return "the simulation gave no verdict: the cube never came to rest in the bin (nor fell off the table)"


def _derived_for(folder: Path, params_name: str) -> Path:
    from levr_log.log import LogFile
    from levr_log.log.metadata import DERIVED_METADATA

    for p in sorted(folder.glob("*.mcap")):
        with LogFile(p) as lf:
            if lf.metadata().get(DERIVED_METADATA, {}).get("params_name") == params_name:
                return p
    raise UserError(f"no retargeting output for {params_name} in {folder}")


def _reload(root: Path) -> str:
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(REPO_ID, root=root, video_backend="pyav")
    item = ds[len(ds) // 2]
    cams = [k for k in ds.meta.features if k.startswith("observation.images.")]
    return (f"reloaded {REPO_ID}: {ds.meta.total_episodes} episode(s), {len(ds)} frames at {ds.fps} fps; "
            f"action {tuple(item['action'].shape)}, state {tuple(item['observation.state'].shape)}, "
            f"{len(cams)} cameras {tuple(item[cams[0]].shape) if cams else ''}")
