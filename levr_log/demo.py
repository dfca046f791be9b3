"""`levr demo`: the whole chain on the embedded default, with no hardware.

stand-in operator ─▶ Quest receiver ─▶ live retargeting ─▶ 1 kHz sim robot  (`levr collect`) ─▶ session.mcap
    ─▶ levr render (frames on simulation time) ─▶ session.cameras.mcap
    ─▶ levr export (LeRobot v3.0) ─▶ dataset/, reloaded with LeRobotDataset
    ─▶ levr retarget --compare (two parameter sets)  ─▶ retargeted/*.mcap + metric table
    ─▶ levr replay --to mujoco --render ─▶ replay.mp4 (+ replay.mcap)
    ─▶ levr view --save / levr report ─▶ session.rrd, report.html

Each step is the real `levr` command in a child process — exactly what a user would type, so the
demo proves the commands, and every artefact comes with the one line that opens it. Nothing in it
depends on the machine's speed. The teleoperation is `levr collect`'s: the stand-in's lines go
through the Quest receiver, the live retargeting and the robot server's request handling on
simulated time, so a busy machine records the same session, only later. The same chain on the wall
clock, over sockets (`levr serve-robot`, `levr teleop`, `levr sim-quest`), is what a lab runs with
a headset; it is not the demo's, because a live sim paced by the wall clock records what the
machine could keep up with: on a starved one (CI, beside a Ray cluster) the live retargeting fell
a second behind and the export rightly refused the session's stale actions. (Late frames are now
skipped, but a host that cannot keep the 1 kHz state stream still records gaps.)
"""

from __future__ import annotations

import os
import shutil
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


SEED = 0  # the cube's start and the stand-in's variation: seed 0 picks it in about 14 s of sim time
LIVE = ("levr serve-robot &  levr teleop --out s.mcap --sim-cameras &  levr sim-quest --motion pick_cube "
        "(README: the five-minute tour)")


def _teleop(out: Path, session: Path) -> None:
    """The stand-in operator picks the cube through the live chain, in lockstep on simulated time."""
    from levr_log.sim.collect import episode_name
    from levr_log.ui import console

    folder = out / "collect"
    _run(["collect", "--out", str(folder), "--episodes", "1", "--seed", str(SEED)], out / "logs" / "collect.log")
    (folder / episode_name(SEED)).rename(session)
    folder.rmdir()
    console.print(f"the same chain live, on the wall clock: {LIVE}", style="dim", soft_wrap=True)


def run_demo(out: Path) -> list[Artefact]:
    """Run the chain; returns the artefacts (each checked to exist)."""
    from levr_log.ui import console

    out = out.resolve()
    _prepare(out)
    logs = out / "logs"
    session = out / "session.mcap"
    t0 = time.monotonic()
    dataset = out / "dataset"
    _step("1/7 the stand-in operator teleoperates the sim robot: Quest receiver → live retargeting → 1 kHz "
          "control, in lockstep on simulated time (levr collect)")
    _teleop(out, session)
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

    arts = [
        Artefact("teleoperated session (raw VR lines, 1 kHz robot and scene state, commands, verdict)", session, f"levr info {session}"),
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
    """What the scene said of the attempt."""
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
