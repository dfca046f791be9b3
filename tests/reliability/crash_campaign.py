"""The crash campaign: SIGKILL levr's writing commands at seeded random moments, then judge what is left.

Shared by `benchmarks/b9_crash.py` (the full campaign: >= 50 kills per command) and
`tests/reliability/test_crash_campaign.py` (a few kills per command). A kill *survives* when every
artefact it leaves is either complete and valid (byte for byte the uninterrupted run's output: every
offline command is deterministic) or visibly incomplete (a `.partial`, an INCOMPLETE export, a capture
that `levr recover` turns into a valid file holding data up to within 1 s of the kill). It is *lost*
otherwise: a final-named file that does not open, a dataset that differs from the reference, a
capture that lost more than a second, or a process the killed command left behind.

The inputs are levr's own stand-ins: `levr serve-robot --backend sim` and `levr sim-quest`.
"""

from __future__ import annotations

import filecmp
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from levr_log.errors import UserError
from levr_log.log import LogFile
from levr_log.log.info import file_info
from levr_log.log.recover import recover

LEVR = [sys.executable, "-m", "levr_log.cli"]
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYOPENGL_PLATFORM": "egl",
       "HF_HUB_OFFLINE": "1", "PYTHONUNBUFFERED": "1"}
LIVE = ("capture", "teleop")
OFFLINE = ("retarget", "render", "export", "replay")
COMMANDS = LIVE + OFFLINE
MAX_LOSS_S = 1.0  # the capture promise
REPO_ID = "local/crash"


@dataclass
class Kill:
    command: str
    at_s: float  # after the command's process started
    survived: bool
    lost: str = ""  # what was lost (empty when it survived)
    state: str = ""  # what the kill left: "absent", "complete", "partial", "recovered 0.23 s"
    loss_s: float | None = None  # captures: kill time − last recovered log time


@dataclass
class Tally:
    tried: int = 0
    survived: int = 0
    lost: list[str] = field(default_factory=list)
    states: dict[str, int] = field(default_factory=dict)
    max_loss_s: float = 0.0

    def add(self, k: Kill) -> None:
        self.tried += 1
        self.survived += k.survived
        if not k.survived:
            self.lost.append(f"{k.at_s:.2f} s: {k.lost}")
        key = k.state.split(" ")[0]
        self.states[key] = self.states.get(key, 0) + 1
        if k.loss_s is not None:
            self.max_loss_s = max(self.max_loss_s, k.loss_s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return True
        except OSError:
            time.sleep(0.05)
    return False


def levr(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([*LEVR, *args], capture_output=True, text=True, timeout=timeout, env=ENV,
                          stdin=subprocess.DEVNULL)


def popen(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*LEVR, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            stdin=subprocess.DEVNULL, env=ENV)


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout_s: float = 30) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def same_tree(a: Path, b: Path) -> str:
    """'' when the two directories hold the same files with the same bytes, else the first difference."""
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    if fa != fb:
        return f"files differ: {sorted(set(map(str, fa)) ^ set(map(str, fb)))[:3]}"
    for f in fa:
        if not filecmp.cmp(a / f, b / f, shallow=False):
            return f"{f} differs"
    return ""


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.Error:
        return []


def _left_behind(children: list[psutil.Process], timeout_s: float = 15.0) -> list[str]:
    """Processes of a killed command still running after `timeout_s` (then killed by us)."""
    _, alive = psutil.wait_procs(children, timeout=timeout_s)
    names = []
    for p in alive:
        try:
            names.append(" ".join(p.cmdline()[:4]))
            p.kill()
        except psutil.Error:
            pass
    return names


class Campaign:
    """One work directory, one sim robot server, one reference session and reference outputs."""

    def __init__(self, work: Path, seed: int, session_s: float = 4.0, say: Callable[[str], None] = print) -> None:
        self.work = Path(work)
        self.rng = random.Random(seed)
        self.session_s = session_s
        self.say = say
        self.robot: subprocess.Popen | None = None
        self.robot_port = 0
        self.ref: dict[str, Path] = {}
        self.ref_s: dict[str, float] = {}  # wall time of the uninterrupted run
        self.ready_s: dict[str, float] = {}

    # -- set-up -----------------------------------------------------------------------------------
    def __enter__(self) -> Campaign:
        self.work.mkdir(parents=True, exist_ok=True)
        self.robot_port = free_port()
        self.robot = popen("serve-robot", "--backend", "sim", "--port", str(self.robot_port))
        if not wait_port(self.robot_port, self.robot):
            raise RuntimeError("levr serve-robot did not start")
        return self

    def __exit__(self, *exc: object) -> None:
        if self.robot is not None:
            stop(self.robot)

    def _live_args(self, command: str, out: Path, quest_port: int) -> list[str]:
        robot = f"127.0.0.1:{self.robot_port}"
        if command == "capture":
            return ["capture", "--out", str(out), "--robot", robot, "--tcp-port", str(quest_port), "--udp-port", "0"]
        return ["teleop", "--out", str(out), "--robot", robot, "--tcp-port", str(quest_port), "--udp-port", "-1",
                "--no-key-clutch", "--sim-cameras"]

    def _offline_args(self, command: str, out: Path) -> list[str]:
        s = str(self.ref["session"])
        if command == "retarget":
            return ["retarget", s, "--out", str(out)]
        if command == "render":
            return ["render", str(self.ref.get("render_input", s)), "--out", str(out)]
        if command == "replay":
            # One view in the log: what `levr render` then draws (three would triple its cost).
            return ["replay", s, "--to", "mujoco", "--cameras", "overhead", "--log", str(out / "replay.mcap")]
        ds = out / "ds"
        resume = ["--resume"] if ds.with_name("ds.partial").exists() else []
        # A synthetic session with a camera: a live session's tail (robot state after the last action)
        # depends on the machine's load, and export refuses one whose actions end > 1 s early.
        return ["export", str(self.ref["synthetic"]), "--repo-id", REPO_ID, "--root", str(ds), *resume]

    def prepare(self, live_session: bool = True, commands: tuple[str, ...] = OFFLINE) -> None:
        """The reference session (live teleop on the sim robot; with `live_session=False` the synthetic
        one, which spares the short test a live run) and the outputs of the offline `commands`."""
        ref = self.work / "ref"
        shutil.rmtree(ref, ignore_errors=True)
        ref.mkdir(parents=True)
        if live_session:
            self._live_reference(ref / "session.mcap")
        cap = ref / "capture.mcap"
        port = free_port()
        t0 = time.monotonic()
        c = popen(*self._live_args("capture", cap, port))
        ok = wait_port(port, c)
        self.ready_s["capture"] = time.monotonic() - t0
        time.sleep(1.0)  # past its start-up: a SIGTERM there is an interrupted start (exit 130)
        stop(c)
        if not ok or c.returncode != 0:
            raise RuntimeError("the reference capture failed")
        from tests.fixtures.sessions import build_session

        self.ref["synthetic"] = build_session(ref / "synthetic.mcap", seconds=3.0, cameras=("wrist",), retarget=True)
        self.ref.setdefault("session", self.ref["synthetic"])
        if not live_session and "render" in commands:
            # The synthetic session has no /sim/state; the sim replay's log has, so render draws that.
            commands = tuple(c for c in commands if c != "render") + ("render",)
            if "replay" not in commands:
                raise ValueError("without the live session, render needs the replay's log")
        for command in commands:
            out = ref / command
            out.mkdir()
            t0 = time.monotonic()
            r = levr(*self._offline_args(command, out))
            self.ref_s[command] = time.monotonic() - t0
            if r.returncode:
                raise RuntimeError(f"the reference `levr {command}` failed: {r.stderr[-2000:]}")
            self.ref[command] = self._output(command, out)
            if command == "replay" and not live_session:
                self.ref["render_input"] = self.ref["replay"]
            self.say(f"reference {command}: {self.ref_s[command]:.1f} s → {self.ref[command].name}")

    def _live_reference(self, session: Path) -> None:
        port = free_port()
        t0 = time.monotonic()
        tele = popen(*self._live_args("teleop", session, port))
        quest = None
        try:
            if not wait_port(port, tele):
                raise RuntimeError("levr teleop did not start")
            self.ready_s["teleop"] = time.monotonic() - t0
            # Stopped while the Quest still streams: actions run to the session's end, as export wants.
            quest = popen("sim-quest", "--motion", "orange_cube", "--duration", "120", "--port", str(port))
            # As many frames as `session_s` at 70 Hz, counted on disk (a busy machine starts the Quest later).
            end = time.monotonic() + 120 + self.session_s
            while time.monotonic() < end and _hand_frames(session) < 70 * self.session_s:
                time.sleep(0.25)
        finally:
            stop(tele, signal.SIGTERM, 60)
            if quest is not None:
                stop(quest)
        if tele.returncode != 0:
            raise RuntimeError(f"the reference teleop exited {tele.returncode}")
        self.ref["session"] = session

    def _output(self, command: str, out: Path) -> Path:
        if command == "export":
            return out / "ds"
        if command == "replay":
            return out / "replay.mcap"
        if command == "retarget":
            return out / (self.ref["session"].stem + ".retarget.mcap")
        return out / (self.ref.get("render_input", self.ref["session"]).stem + ".cameras.mcap")

    # -- kills ------------------------------------------------------------------------------------
    def kill_offline(self, command: str, out: Path) -> Kill:
        """Start `levr COMMAND` into `out`, SIGKILL it at a random moment, judge `out`."""
        out.mkdir(parents=True, exist_ok=True)
        at = self.rng.uniform(0.0, 1.1 * self.ref_s[command])
        proc = popen(*self._offline_args(command, out))
        finished = _sleep_unless_exited(proc, at)
        children = _descendants(proc.pid)
        if not finished:
            proc.kill()
        proc.wait()
        left = _left_behind(children)
        k = self._judge_offline(command, out, at, finished and proc.returncode == 0)
        if left:
            k.survived, k.lost = False, f"left running: {left}"
        if finished and proc.returncode != 0:
            k.survived, k.lost = False, f"exited {proc.returncode} without being killed"
        return k

    def _judge_offline(self, command: str, out: Path, at: float, finished: bool) -> Kill:
        final, ref = self._output(command, out), self.ref[command]
        if command == "export":
            partial = final.with_name("ds.partial")
            if final.exists():
                diff = same_tree(final, ref)
                if diff:
                    return Kill(command, at, False, f"{final.name} is published but not the reference: {diff}", "complete")
                shutil.rmtree(final)
                shutil.rmtree(partial, ignore_errors=True)  # a kill in the last rmtree of the promotion
                return Kill(command, at, True, state="complete")
            if partial.exists():
                if (partial / "meta" / "info.json").exists():
                    return Kill(command, at, False, "ds.partial looks like a dataset (meta/info.json)", "partial")
                return Kill(command, at, True, state="partial")  # the next export of this command resumes it
            return Kill(command, at, True, state="absent")
        leftovers = [p for p in out.iterdir() if p != final]
        bad = [p.name for p in leftovers if not p.name.endswith(".partial")]
        state = "complete" if final.exists() else ("partial" if leftovers else "absent")
        k = Kill(command, at, True, state=state)
        if bad:
            k.survived, k.lost = False, f"unmarked leftovers {bad}"
        elif final.exists() and not filecmp.cmp(final, ref, shallow=False):
            k.survived, k.lost = False, f"{final.name} is final-named but not the complete output ({_opens(final)})"
        shutil.rmtree(out)
        return k

    def finish_export(self, out: Path) -> str:
        """After the export kills: one uninterrupted `--resume` must publish the reference dataset."""
        if not (out / "ds.partial").exists():
            return ""
        r = levr(*self._offline_args("export", out))
        if r.returncode:
            return f"--resume failed: {r.stderr.strip()[-300:]}"
        return same_tree(out / "ds", self.ref["export"])

    def kill_live(self, command: str, out: Path, starting: bool | None = None) -> Kill:
        """`levr capture`/`teleop` fed by `levr sim-quest` and the sim robot, SIGKILLed at a random moment:
        while it starts (before it listens; a quarter of the kills unless `starting` says) or while it
        records (after its file exists)."""
        port = free_port()
        if starting is None:
            starting = self.rng.random() < 0.25
        ready_s = self.ready_s.get(command, self.ready_s["capture"])
        delay = self.rng.uniform(0.0, ready_s) if starting else self.rng.uniform(0.1, 3.0)
        t0 = time.monotonic()
        proc = popen(*self._live_args(command, out, port))
        quest: list[subprocess.Popen] = []
        listening = threading.Event()

        def feed() -> None:  # the stand-in Quest connects as soon as the command listens
            if wait_port(port, proc, 120):
                listening.set()
                quest.append(popen("sim-quest", "--motion", "orange_cube", "--duration", "60", "--port", str(port)))

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        if not starting:
            listening.wait(120)
            end = time.monotonic() + 120
            while not out.exists() and proc.poll() is None and time.monotonic() < end:
                time.sleep(0.02)
        finished = _sleep_unless_exited(proc, delay)
        at = time.monotonic() - t0
        children = _descendants(proc.pid)
        kill_ns = time.time_ns()
        if not finished:
            proc.kill()
        proc.wait()
        feeder.join(130)
        for q in quest:
            stop(q)
        left = _left_behind(children)
        k = self._judge_live(command, out, at, kill_ns)
        if finished:
            k.survived, k.lost = False, f"exited {proc.returncode} before the kill"
        if left:
            k.survived, k.lost = False, f"left running: {left}"
        return k

    def _judge_live(self, command: str, out: Path, at: float, kill_ns: int) -> Kill:
        if not out.exists():
            return Kill(command, at, True, state="absent")
        try:
            file_info(out)
            return Kill(command, at, False, "a killed capture's file opens as if it were finished", "complete")
        except UserError as e:
            if "truncated" not in str(e) and "levr recover" not in str(e) and "empty" not in str(e):
                return Kill(command, at, False, f"levr info says {e}", "broken")
        except Exception as e:  # noqa: BLE001 — a crash of levr info is what the campaign looks for
            return Kill(command, at, False, f"levr info crashed: {type(e).__name__}: {e}", "broken")
        fixed = out.with_name(out.stem + ".fixed.mcap")
        try:
            rep = recover(out, fixed)
        except UserError as e:  # a file ending inside its header: only if it was killed right at creation
            age_s = (kill_ns - out.stat().st_mtime_ns) / 1e9
            ok = out.stat().st_size < 4096
            return Kill(command, at, ok, "" if ok else f"levr recover: {e}", f"unrecoverable-header ({age_s:.2f} s)")
        except Exception as e:  # noqa: BLE001
            return Kill(command, at, False, f"levr recover crashed: {type(e).__name__}: {e}", "broken")
        try:
            file_info(fixed)
        except Exception as e:  # noqa: BLE001
            return Kill(command, at, False, f"the recovered file does not open: {e}", "broken")
        with LogFile(fixed) as lf:
            started_ns = int(lf.metadata().get("levr.session", {}).get("start_time_ns", "0") or 0)
        last_ns = rep.end_ns if rep.messages else started_ns
        loss_s = max(0.0, (kill_ns - max(last_ns, started_ns)) / 1e9)
        k = Kill(command, at, loss_s <= MAX_LOSS_S, state=f"recovered {loss_s:.2f} s", loss_s=loss_s)
        if not k.survived:
            k.lost = f"{loss_s:.2f} s before the kill ({rep.messages} messages recovered)"
        out.unlink()
        fixed.unlink()
        return k

    def run(self, command: str, kills: int) -> Tally:
        tally = Tally()
        out = self.work / command
        shutil.rmtree(out, ignore_errors=True)
        for i in range(kills):
            if command in LIVE:
                out.mkdir(parents=True, exist_ok=True)
                k = self.kill_live(command, out / f"k{i:03d}.mcap")
            else:
                k = self.kill_offline(command, out)
            tally.add(k)
            if not k.survived:
                self.say(f"  {command} kill {i} at {k.at_s:.2f} s LOST: {k.lost}")
        if command == "export":
            diff = self.finish_export(out)
            if diff:
                tally.lost.append(f"after the kills: {diff}")
                tally.survived -= 1
        return tally


def _hand_frames(session: Path) -> int:
    try:
        return recover(session, session.with_name(".peek.mcap")).per_topic.get("/vr/right_hand", 0)
    except UserError:
        return 0


def _sleep_unless_exited(proc: subprocess.Popen, seconds: float) -> bool:
    """Sleep `seconds`; True if the process exited by itself meanwhile."""
    try:
        proc.wait(max(seconds, 0.0))
        return True
    except subprocess.TimeoutExpired:
        return False


def _opens(path: Path) -> str:
    try:
        file_info(path)
        return "it opens, with less in it"
    except Exception as e:  # noqa: BLE001
        return f"levr info: {e}"
