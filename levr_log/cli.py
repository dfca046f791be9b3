"""The `levr` command line: one thin function per command; the work lives in the stages."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from levr_log.errors import UserError

_RAY_HELP = ("Run on a Ray cluster, one task per session: auto (the cluster `ray start` made), local (an "
             "in-process one) or HOST:PORT of its head. Inputs and outputs must be on a path every node sees.")
_CATALOG_HELP = "Take the sessions from this `levr catalog` Parquet file (with --where) instead of arguments."
_WHERE_HELP = "SQL condition on the catalog's columns, evaluated by DuckDB, e.g. \"verdict = 'keep' AND task LIKE '%cube%'\"."

app = typer.Typer(
    name="levr",
    help="Record VR teleoperation losslessly, re-retarget offline, export LeRobot datasets, replay.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # help texts are plain: NAME=VIEW[@WxH][:FPS] must not be read as markup
    context_settings={"help_option_names": ["-h", "--help"]},
)


@app.command()
def info(
    files: Annotated[list[Path], typer.Argument(help="MCAP files to summarise.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object per file, for scripts.")] = False,
) -> None:
    """Summarise log files: duration, topics, counts, rates, gaps, schemas, metadata.

    Example: levr info session.mcap session.retarget.mcap --json
    """
    from levr_log.log.info import file_info
    from levr_log.retarget.jumps import session_jumps
    from levr_log.ui import print_file_info

    damaged = []
    for f in files:
        i = file_info(f)
        # Arm targets a robot cannot follow are a fact about the data, said where a lab looks first.
        jumps = session_jumps(f) if not i.damage else None
        if as_json:
            print(json.dumps({**i.as_dict(), **({"arm_actions": jumps} if jumps else {})}, sort_keys=True))
        else:
            print_file_info(i)
            if jumps:
                print(f"  arm actions: {jumps}")
        if i.damage:
            damaged.append(i.damage_sentence)
    if damaged:  # what could be read is printed above; the exit says the file is not whole
        raise UserError(damaged[0] if len(damaged) == 1 else f"{len(damaged)} of {len(files)} files are damaged; "
                        f"the first: {damaged[0]}")


@app.command()
def recover(
    src: Annotated[Path, typer.Argument(help="The damaged or truncated MCAP file.")],
    dst: Annotated[Path, typer.Argument(help="Where to write the recovered file.")],
) -> None:
    """Rewrite a truncated MCAP file (e.g. a killed recorder's) into a valid one.

    Every complete, intact chunk is kept; the report says how much came back.
    Example: levr recover crashed.mcap fixed.mcap
    """
    from levr_log.log.recover import recover as do_recover
    from levr_log.ui import console

    r = do_recover(src, dst)
    console.print(
        f"recovered {r.messages} messages ({r.duration_s:.2f} s) in {r.chunks_kept} chunks, "
        f"{r.attachments} attachments, {r.metadata} metadata records → {dst}"
    )
    if r.chunks_damaged:
        console.print(f"skipped {r.chunks_damaged} damaged chunks")
    if r.resyncs:
        console.print(f"the records broke at {r.resyncs} place(s): {r.bytes_skipped} bytes skipped to the next "
                      "chunk the file's index names")
    if r.chunks_found_by_index:
        console.print(f"{r.chunks_found_by_index} chunks the damage hid from the walk were read where the index says")
    if r.chunks_duplicate:
        console.print(f"left out {r.chunks_duplicate} byte-for-byte copies of chunks already kept")
    if r.messages_undeclared:
        console.print(f"dropped {r.messages_undeclared} messages of intact chunks: their channels were declared "
                      "only in a damaged chunk and the file has no summary repeating them")
    if r.complete and not r.chunks_damaged:
        console.print("the input was complete; nothing was lost")
    elif r.complete:
        console.print("the input ran to its end")
    else:
        console.print(f"read {r.bytes_read} of {r.bytes_in} bytes; the rest was an incomplete chunk or tail")
    for topic, n in sorted(r.per_topic.items()):
        console.print(f"  {topic}: {n}")


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Directory for the demo's artefacts (replaced on every run).")] = Path("demo_out"),
) -> None:
    """Run the whole chain on the embedded default, no hardware: the stand-in operator teleoperates
    the sim robot (Quest receiver, live retargeting, 1 kHz control, in lockstep on simulated time), its
    three cameras are rendered, the session is re-retargeted offline with a second parameter set
    (metrics side by side), exported to LeRobot and reloaded, replayed into MuJoCo to a video, and
    written as a Rerun recording and an HTML report.

    Example: levr demo --out demo_out
    """
    from levr_log.demo import run_demo

    run_demo(out)


@app.command()
def view(
    files: Annotated[list[Path], typer.Argument(help="The session MCAP, then any derived files (e.g. retarget outputs).")],
    save: Annotated[Path | None, typer.Option(help="Write the recording to this .rrd file (no display needed).")] = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open a native Rerun viewer.")] = False,
    serve: Annotated[bool, typer.Option("--serve", help="Serve a web viewer until Ctrl-C.")] = False,
    pose_hz: Annotated[float, typer.Option(help="Rate at which the 3D robot is posed from joint state.")] = 30.0,
) -> None:
    """Show a session in Rerun: hands (raw and in the robot base frame), the robot measured and
    commanded, cameras, joint plots with limits, retarget diagnostics and events on one timeline.

    Example: levr view session.mcap session.retarget.mcap --save session.rrd
    """
    from levr_log.ui import console
    from levr_log.viz.view import keep_serving
    from levr_log.viz.view import view as do_view

    s = do_view(files, save=save, spawn=spawn, serve=serve, pose_hz=pose_hz)
    console.print(f"{', '.join(str(f) for f in s.files)}: {s.duration_s:.2f} s → {s.output}")
    console.print(f"  hands: {s.hand_frames or 'none'}; robot poses: {s.robot_poses}; images: {s.images or 'none'}")
    console.print(f"  plot series: {s.plot_series}; events: {s.events}; hands mapped with {s.calibration}")
    if serve:
        console.print("serving; press Ctrl-C to stop")
        keep_serving()


@app.command()
def report(
    files: Annotated[list[Path], typer.Argument(help="Session MCAP files, one section each, and any derived files (e.g. `levr render` cameras), which join their session.")],
    out: Annotated[Path, typer.Option(help="The HTML file to write.")] = Path("report.html"),
    workers: Annotated[int, typer.Option(min=1, help="Sessions summarised in parallel (processes).")] = 1,
    ray: Annotated[str | None, typer.Option(help=_RAY_HELP)] = None,
) -> None:
    """Write a self-contained HTML report: tracking rate and jitter, dropouts, camera drops, latency,
    retarget quality, joint-limit proximity, camera thumbnails and a keep/check/discard verdict.

    Example: levr report sessions/*.mcap --out report.html
    Example: levr report sim.mcap sim.cameras.mcap --out report.html
    """
    from levr_log.ui import console
    from levr_log.viz.report import report as do_report

    with _engine(ray, workers) as eng:
        r = do_report(files, out, eng)
    for name, verdict, duration_s, figures in r.sessions:
        console.print(f"  {name}: {duration_s:.1f} s, {verdict} ({len(figures)} plots)")
    console.print(f"wrote {r.out}")


@app.command("serve-robot")
def serve_robot(
    backend: Annotated[str, typer.Option(help="sim (MuJoCo), franka (franky), xhand (franky + XHand SDK) or lerobot (a LeRobot arm class, e.g. SO-101).")] = "sim",
    host: Annotated[str, typer.Option(help="Address to listen on; anything but loopback needs --secret.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port (the reference server's is 5000).")] = 5000,
    realtime: Annotated[bool, typer.Option("--realtime/--fast", help="sim: 1 kHz in real time, or as fast as possible.")] = True,
    secret: Annotated[str, typer.Option(envvar="LEVR_ROBOT_SECRET", help="Shared secret clients must AUTH with.")] = "",
    clamp: Annotated[bool, typer.Option(help="Clamp out-of-limit targets (and say so) instead of refusing them.")] = False,
    limits: Annotated[Path | None, typer.Option(help="YAML overriding the joint limits (see levr_log/robot/limits.py).")] = None,
    log: Annotated[Path | None, typer.Option(help="Log the 1 kHz state, setpoints and received commands to MCAP.")] = None,
    robot_ip: Annotated[str | None, typer.Option(help="franka/xhand: the robot's FCI address.")] = None,
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="sim: the robot to simulate, a built-in (`levr embodiments`) or a YAML file (default franka_xhand).")] = None,
    robot_config: Annotated[Path | None, typer.Option(help="lerobot: YAML of the LeRobot robot config's fields (port, id, use_degrees, ...).")] = None,
    rate_hz: Annotated[float | None, typer.Option(help="lerobot: control rate, one bus read and write per period (default 50).")] = None,
    cube_seed: Annotated[int | None, typer.Option(help="sim: start the orange cube where this seed puts it (as levr collect and the levr_cube env do).")] = None,
) -> None:
    """Serve the robot I/O protocol (reference-compatible, plus levr's extensions) over a 1 kHz Ruckig loop.

    Example: levr serve-robot --backend sim --port 5000 --log robot_state.mcap

    Example: levr serve-robot --embodiment so101 --port 5001

    Example: levr serve-robot --backend lerobot --embodiment so101 --robot-config so101.yaml
    """
    from levr_log.robot.server import build_server, serve_until_interrupted
    from levr_log.ui import console

    server = build_server(backend, host=host, port=port, secret=secret, clamp=clamp, realtime=realtime,
                          log_path=str(log) if log else None, limits_path=str(limits) if limits else None,
                          robot_ip=robot_ip, embodiment=embodiment,
                          robot_config=str(robot_config) if robot_config else None, rate_hz=rate_hz,
                          cube_seed=cube_seed)
    serve_until_interrupted(server, say=lambda s: console.print(s, soft_wrap=True))


@app.command()
def replay(
    session: Annotated[Path, typer.Argument(help="The session MCAP file.")],
    retargeted: Annotated[Path | None, typer.Option(help="A `levr retarget` output to play instead of the session's own /retarget/*.")] = None,
    to: Annotated[str, typer.Option(help="mujoco (in-process sim) or robot (a robot server).")] = "mujoco",
    host: Annotated[str, typer.Option(help="--to robot: the robot server's address.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="--to robot: the robot server's port.")] = 5000,
    secret: Annotated[str | None, typer.Option(envvar="LEVR_ROBOT_SECRET", help="--to robot: shared secret, if the server asks.")] = None,
    speed: Annotated[float, typer.Option(help="Timeline scale: 2 plays twice as fast as recorded.")] = 1.0,
    render: Annotated[Path | None, typer.Option(help="--to mujoco: write the cameras side by side to this MP4.")] = None,
    cameras: Annotated[str, typer.Option(help="Cameras to render, comma-separated.")] = "overhead,third_person,wrist",
    log: Annotated[Path | None, typer.Option(help="Log the replay itself (joint state, commands, cameras) as a session.")] = None,
    yes: Annotated[bool, typer.Option("--yes", help="Do not ask before moving a real robot.")] = False,
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="The robot to replay on (default: the one the actions are for; a different one is refused).")] = None,
) -> None:
    """Play a session's (re-)retargeted actions with their original timing into MuJoCo or to a robot,
    after a slow move to the first pose, and report the tracking error per joint.

    Example: levr replay session.mcap --retargeted session.retarget.mcap --to mujoco --render replay.mp4
    Example: levr replay session.mcap --to robot --host 192.168.1.20 --speed 0.5
    """
    from levr_log.replay import run_replay, summary
    from levr_log.ui import console, progress

    with progress() as bar:
        task = bar.add_task("replaying", total=None)
        r = run_replay(session, retargeted=retargeted, to=to, host=host, port=port, secret=secret, speed=speed,
                       render=render, cameras=cameras, log=log, yes=yes, ask=typer.confirm, embodiment=embodiment,
                       progress=lambda done, total: bar.update(task, completed=done, total=total))
    for line in summary(r):
        console.print(line, soft_wrap=True)


@app.command()
def teleop(
    out: Annotated[Path, typer.Option(help="The session file to write (never overwritten).")],
    robot: Annotated[str, typer.Option(help="HOST:PORT of the robot server (levr serve-robot or the reference one), or lerobot:TYPE for one of LeRobot's arms driven directly (e.g. lerobot:so101_follower, with --robot-config).")] = "127.0.0.1:5000",
    robot_config: Annotated[Path | None, typer.Option(help="--robot lerobot:TYPE: YAML of the LeRobot robot config's fields (port, id, use_degrees, ...).")] = None,
    params: Annotated[str | None, typer.Option("--params", "-p", help="Retargeting parameters: YAML or a shipped set (default: the embodiment's own).")] = None,
    secret: Annotated[str | None, typer.Option(envvar="LEVR_ROBOT_SECRET", help="Shared secret, if the robot server asks.")] = None,
    task: Annotated[str, typer.Option(help="Task description stored with the session.")] = "",
    camera: Annotated[list[str] | None, typer.Option(help="NAME=SPEC, repeatable (as in levr capture).")] = None,
    sim_cameras: Annotated[bool, typer.Option("--sim-cameras", help="Record the sim scene's three cameras.")] = False,
    duration: Annotated[float | None, typer.Option(help="Stop after this many seconds (default: Ctrl-C).")] = None,
    tcp_port: Annotated[int, typer.Option(help="Quest TCP port (0: any free port).")] = 8000,
    udp_port: Annotated[int, typer.Option(help="Quest UDP port (-1: none).")] = 9000,
    bind: Annotated[str, typer.Option(help="Address the Quest receiver listens on.")] = "127.0.0.1",
    allow: Annotated[list[str] | None, typer.Option(help="Take Quest packets only from this address (repeatable); others are dropped and counted.")] = None,
    key_clutch: Annotated[bool, typer.Option(help="Space/c toggles the clutch when stdin is a terminal.")] = True,
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="The robot: a built-in (`levr embodiments`) or a YAML file (default: the one the robot server runs, else franka_xhand).")] = None,
    inline_retarget: Annotated[bool, typer.Option("--inline-retarget", help="Retarget on the receiver's thread instead of a process of its own (for comparison; slower under load).")] = False,
) -> None:
    """Live teleoperation: Quest hand tracking → the retargeting pipeline → the robot, at the tracking rate,
    recording everything (raw lines, hands, retarget outputs, commands with stage timestamps, robot state, cameras).

    The clutch is the legacy leftFist gesture or the space key; releasing it re-anchors on the measured arm pose.
    Example: levr teleop --out session.mcap --robot 127.0.0.1:5000 --sim-cameras --task "pick the cube"

    Example: levr teleop --out so101.mcap --robot lerobot:so101_follower --robot-config so101.yaml
    """
    from levr_log.capture.quest.server import QuestServerConfig, exposure_warning, parse_allow
    from levr_log.live import TeleopConfig, ready_line, run_teleop, summary_lines
    from levr_log.ui import console

    cfg = TeleopConfig(out=out, robot=robot, robot_config=str(robot_config) if robot_config else None,
                       params=params, embodiment=embodiment, secret=secret, task=task, cameras=camera or [],
                       sim_cameras=sim_cameras, duration_s=duration, key_clutch=key_clutch, retarget_process=not inline_retarget,
                       quest=QuestServerConfig(bind=bind, tcp_port=tcp_port, udp_port=None if udp_port < 0 else udp_port,
                                               allow=parse_allow(allow)))
    _warn_exposed(exposure_warning(cfg.quest))

    def ready(cap) -> None:
        console.print(ready_line(cap, cfg), soft_wrap=True)

    for line in summary_lines(run_teleop(cfg, on_ready=ready)):
        console.print(line, soft_wrap=True)


@app.command()
def capture(
    out: Annotated[Path, typer.Option(help="The session file to write (never overwritten).")],
    task: Annotated[str, typer.Option(help="Task description stored with the session.")] = "",
    camera: Annotated[list[str] | None, typer.Option(help="NAME=SPEC, repeatable: wrist=/dev/video0@640x480:30, overhead=sim:overhead, side=file:clip.mp4.")] = None,
    sim_cameras: Annotated[bool, typer.Option("--sim-cameras", help="Add the sim scene's overhead, third_person and wrist views (320x240, 30 fps).")] = False,
    robot: Annotated[str | None, typer.Option(help="HOST:PORT of the robot I/O server: log its state stream (sim cameras mirror it).")] = None,
    duration: Annotated[float | None, typer.Option(help="Stop after this many seconds (default: Ctrl-C).")] = None,
    tcp_port: Annotated[int, typer.Option(help="TCP port for the headset (0: any free port).")] = 8000,
    udp_port: Annotated[int, typer.Option(help="UDP port for the headset (0: any free port).")] = 9000,
    bind: Annotated[str, typer.Option(help="Address to listen on (0.0.0.0 for Wi-Fi; loopback suits adb reverse).")] = "127.0.0.1",
    allow: Annotated[list[str] | None, typer.Option(help="Take Quest packets only from this address (repeatable); others are dropped and counted.")] = None,
    adb_reverse: Annotated[bool, typer.Option("--adb-reverse", help="Run `adb reverse tcp:PORT tcp:PORT` for a USB-connected headset.")] = False,
    pinky_shifted: Annotated[bool | None, typer.Option("--pinky-shifted/--no-pinky-shifted", help="Override the little-finger layout (default: from the app dialect).")] = None,
    image_codec: Annotated[str, typer.Option(help="Lossless frame storage: raw (RawImage + zstd, least CPU) or png.")] = "raw",
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="The robot recorded: a built-in (`levr embodiments`) or a YAML file (default franka_xhand).")] = None,
) -> None:
    """Record a session: every Quest line (both app dialects, TCP and UDP), cameras and robot state, losslessly.

    Example: levr capture --out session.mcap --task "pick the orange cube" --sim-cameras --robot 127.0.0.1:5000
    """
    from levr_log.capture.session import capture_config, run_capture
    from levr_log.capture.status import LiveStatus, print_ready, print_summary
    from levr_log.embodiment import DEFAULT, load_embodiment
    from levr_log.log import graceful_signals

    cfg = capture_config(out=out, task=task, cameras=camera, sim_cameras=sim_cameras, robot=robot, duration_s=duration,
                         tcp_port=tcp_port, udp_port=udp_port, bind=bind, adb=adb_reverse, pinky_shifted=pinky_shifted,
                         image_codec=image_codec, embodiment=load_embodiment(embodiment or DEFAULT), allow=allow)
    from levr_log.capture.quest.server import exposure_warning

    _warn_exposed(exposure_warning(cfg.quest))
    with graceful_signals(), LiveStatus() as live:
        summary = run_capture(cfg, on_ready=print_ready, on_status=live.update)
    print_summary(summary)


def _warn_exposed(warning: str | None) -> None:
    if warning:
        print(f"levr: {warning}", file=sys.stderr)


@app.command("sim-quest")
def sim_quest(
    motion: Annotated[str, typer.Option(help="Synthetic motion: orange_cube (the gesture), pick_cube (grasps and drops the cube in the bin) or pinch_cycle.")] = "orange_cube",
    duration: Annotated[float, typer.Option(help="Seconds of synthetic motion to stream.")] = 12.0,
    replay: Annotated[Path | None, typer.Option(help="Stream the raw lines of this recorded session instead.")] = None,
    fast: Annotated[bool, typer.Option("--fast", help="With --replay: as fast as possible, not in original timing.")] = False,
    host: Annotated[str, typer.Option(help="Where levr capture listens.")] = "127.0.0.1",
    port: Annotated[int | None, typer.Option(help="Port (default 8000 for TCP, 9000 for UDP).")] = None,
    transport: Annotated[str | None, typer.Option(help="tcp or udp (default tcp; a replay uses the recorded one).")] = None,
    dialect: Annotated[str, typer.Option(help="hts (current app, both hands) or legacy (LeFranX-era build).")] = "hts",
    rate: Annotated[float, typer.Option(help="Updates per second (the Quest sends ~70 Hz over USB).")] = 70.0,
    debug_header: Annotated[bool, typer.Option("--debug-header", help="Add the app's '| f = .. | t = ..' header.")] = False,
    hands: Annotated[str, typer.Option(help="Hands to stream: right, left or right,left.")] = "right,left",
    head: Annotated[bool, typer.Option("--head", help="Also stream the head pose (HTS, its own connection).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print what was sent as one JSON object.")] = False,
) -> None:
    """A stand-in Quest: stream a synthetic operator's hands, or a recorded session, over the real wire protocol.

    Example: levr sim-quest --motion orange_cube --duration 20 --port 8000
    """
    from levr_log.capture.sim_quest.stream import run_sim_quest
    from levr_log.log import graceful_signals
    from levr_log.ui import console

    with graceful_signals():
        r = run_sim_quest(motion=motion, duration_s=duration, replay=replay, fast=fast, host=host, port=port,
                          transport=transport, dialect=dialect, rate_hz=rate, debug_header=debug_header, hands=hands,
                          head=head)
    if as_json:
        print(json.dumps(r.as_dict(), sort_keys=True))
    else:
        packets = ", ".join(f"{k} {v}" for k, v in sorted(r.packets.items()))
        console.print(f"sent {r.lines} lines ({packets}) over {r.connections} connections"
                      f"{f' + {r.probes} probes' if r.probes else ''} in {r.duration_s:.1f} s; {r.stopped_because}")


@app.command()
def collect(
    out: Annotated[Path, typer.Option(help="Directory for the sessions (episode_SEED.mcap each).")] = ...,
    episodes: Annotated[int, typer.Option(min=1, help="How many demonstrations, one per seed.")] = 10,
    seed: Annotated[int, typer.Option(help="The first seed (then seed+1, …): it sets the cube's start and the operator's variation.")] = 0,
    embodiment: Annotated[str | None, typer.Option(help="Built-in name or YAML file (default franka_xhand).")] = None,
    params: Annotated[str | None, typer.Option(help="Retargeting parameters: file or shipped name (default: the embodiment's).")] = None,
    time_limit: Annotated[float | None, typer.Option(help="Seconds of sim time before an attempt counts as failed (default: the motion's length, 2 s for each of its waits for the robot, and 3 s).")] = None,
    workers: Annotated[int, typer.Option(min=1, help="Episodes run in this many processes at once (each seed's file is the same either way).")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object per episode.")] = False,
) -> None:
    """Collect demonstrations in simulation, in lockstep on simulation time: the stand-in operator's
    orange-cube motion (adapted to where the cube lies, varied per seed) through the Quest receiver,
    live retargeting and the 1 kHz sim robot, each recorded as a teleop session with its SUCCESS or
    FAILURE event. The same seed gives the same outcome on any machine, idle or busy.

    Example: levr collect --out demos --episodes 20
    Example: levr collect --out demos --episodes 50 --workers 2
    Example: levr render demos/*.mcap && levr export demos/*.mcap --repo-id me/cube --root datasets/cube
    """
    from levr_log.embodiment import DEFAULT
    from levr_log.sim.collect import CollectConfig, collect, outcome_line
    from levr_log.ui import console

    cfg = CollectConfig(embodiment=embodiment or DEFAULT, params=params, time_limit_s=time_limit)
    seeds = list(range(seed, seed + episodes))

    def say(r) -> None:
        if as_json:
            print(json.dumps({"seed": r.seed, "path": str(r.path), "outcome": r.outcome.kind, "reason": r.outcome.reason,
                              "outcome_s": r.outcome.t_ns / 1e9, "sim_s": r.sim_s, "wall_s": round(r.wall_s, 2)}))
        else:
            console.print(outcome_line(r), soft_wrap=True)

    results = collect(cfg, seeds, out, on_episode=say, workers=workers)
    ok = sum(r.success for r in results)
    if not as_json:
        console.print(f"{ok}/{len(results)} succeeded ({100 * ok / len(results):.0f} %) → {out}", soft_wrap=True)


@app.command()
def calibrate(
    session: Annotated[Path, typer.Argument(help="A session with the operator's hand open and flat somewhere in it.")],
    out: Annotated[Path, typer.Option(help="The parameter file to write (the base set plus hand.finger_scales).")],
    params: Annotated[str | None, typer.Option("--params", "-p", help="The base parameter set (default: the embodiment's own).")] = None,
    start: Annotated[float | None, typer.Option(help="Window start, seconds from the session's first frame.")] = None,
    end: Annotated[float | None, typer.Option(help="Window end, seconds from the session's first frame.")] = None,
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="The robot hand to calibrate for (default: the session's).")] = None,
) -> None:
    """Calibrate the retargeting to one operator's hand: per-finger scales from the straightest
    (open, flat hand) frames of a window, written as a parameter file for `levr retarget --params`
    and `levr teleop --params` — old sessions re-retarget with it too.

    Example: levr calibrate warmup.mcap --start 0 --end 3 --out alice.yaml
    Example: levr retarget old_session.mcap --params alice.yaml
    """
    from levr_log.embodiment.session import embodiment_arg
    from levr_log.retarget import load_params
    from levr_log.retarget.calibrate import calibrate as run_calibration
    from levr_log.ui import console

    if out.exists():
        raise UserError(f"{out}: exists; choose another --out (a calibration is never overwritten)")
    robot = embodiment_arg(embodiment, session)
    base = load_params(params or robot.spec.params)
    cal = run_calibration(session, base, robot, start, end)
    out.write_text(cal.params.to_yaml(), encoding="utf-8")
    fingers = ", ".join(f"{h * 1e3:.0f}→{r * 1e3:.0f} mm ×{s:.3f}" for h, r, s in
                        zip(cal.human_lengths_m, cal.robot_lengths_m, cal.finger_scales, strict=True))
    console.print(f"calibrated on {cal.frames_used} frames (thumb first, wrist → tip, human → robot): {fingers}", soft_wrap=True)
    console.print(f"wrote {out} (params {cal.params.name}, hash {cal.params.hash[:12]})")


@app.command()
def retarget(
    sessions: Annotated[list[Path] | None, typer.Argument(help="Session MCAP files to (re-)retarget.")] = None,
    params: Annotated[str | None, typer.Option("--params", "-p", help="Parameter YAML, or a shipped set (xhand_franka, xhand_franka_v2, xhand_franka_smooth, default, so101). Default: the embodiment's own set.")] = None,
    compare: Annotated[tuple[str, str] | None, typer.Option(help="Two parameter sets (files or shipped names): run both, print their metrics side by side.")] = None,
    out: Annotated[Path | None, typer.Option(help="Directory for the derived files (default: next to each session).")] = None,
    workers: Annotated[int, typer.Option(min=1, help="Sessions retargeted in parallel (processes).")] = 1,
    embodiment: Annotated[str | None, typer.Option("--embodiment", "-e", help="Retarget onto this robot: a built-in (see `levr embodiments`) or a YAML file. Default: the session's own.")] = None,
    ray: Annotated[str | None, typer.Option(help=_RAY_HELP)] = None,
    catalog: Annotated[Path | None, typer.Option(help=_CATALOG_HELP)] = None,
    where: Annotated[str | None, typer.Option(help=_WHERE_HELP)] = None,
) -> None:
    """Re-run arm IK and hand retargeting on recorded sessions, writing <session>.retarget.mcap each
    (outputs + parameters + their hash + the source's sha256; same inputs → same bytes), then a
    per-session and overall quality summary. With --embodiment, onto another robot:
    <session>.retarget.<embodiment>.mcap.

    Example: levr retarget sessions/*.mcap --params my_xhand.yaml --out derived/ --workers 2
    Example: levr retarget session.mcap --compare xhand_franka xhand_franka_smooth
    Example: levr retarget session.mcap --embodiment ur5_allegro
    Example: levr retarget --catalog catalog.parquet --where "verdict = 'keep'" --ray auto
    """
    from levr_log.embodiment import load_embodiment
    from levr_log.retarget import load_params, retarget_many
    from levr_log.retarget.report import compare_table, jump_lines, paths_line, summary_table
    from levr_log.retarget.session import plan
    from levr_log.ui import console, progress

    if params is not None and compare is not None:
        raise UserError("use either --params or --compare, not both")
    sets = [load_params(p) for p in compare] if compare else ([load_params(params)] if params else None)
    robot = load_embodiment(embodiment) if embodiment else None
    jobs, total = plan(_chosen(sessions, catalog, where), sets, out, robot)
    with progress() as bar, _engine(ray, workers) as eng:
        task = bar.add_task("retargeting", total=total)
        results = retarget_many(jobs, progress=lambda n: bar.advance(task, n), engine=eng)
    if compare:
        console.print(compare_table([r for r in results if r.params_hash == sets[0].hash],
                                    [r for r in results if r.params_hash == sets[1].hash]))
    else:
        console.print(summary_table(results))
    for line in jump_lines(results):
        console.print(line, style="yellow", markup=False, highlight=False)
    console.print(paths_line(results))


@app.command()
def render(
    sessions: Annotated[list[Path] | None, typer.Argument(help="Sim session MCAP files (recorded with --sim-cameras).")] = None,
    camera: Annotated[list[str] | None, typer.Option("--camera", help="NAME=VIEW[@WxH][:FPS], repeatable: a scene camera (overhead, third_person, wrist) or look:EYE>TARGET[/FOVY] in metres/degrees. Default: the views the session was recorded with.")] = None,
    out: Annotated[Path | None, typer.Option(help="Directory for the derived files (default: next to each session).")] = None,
    workers: Annotated[int, typer.Option(min=1, help="Sessions rendered in parallel (processes).")] = 1,
    ray: Annotated[str | None, typer.Option(help=_RAY_HELP)] = None,
    catalog: Annotated[Path | None, typer.Option(help=_CATALOG_HELP)] = None,
    where: Annotated[str | None, typer.Option(help=_WHERE_HELP)] = None,
) -> None:
    """Draw a sim session's camera frames from its logged sim state, one per 1/fps of simulated time,
    into <session>.cameras.mcap (lossless frames + calibration, the source's sha256; same inputs → same
    bytes). Export, view and report read it like any derived file.

    Example: levr render session.mcap
    Example: levr render demos/*.mcap   (again: the cameras files already there are skipped)
    Example: levr render session.mcap --camera top=overhead@640x480:15 --camera side=look:1.3,0.9,0.9>0.45,0,0.1/50
    """
    from levr_log.render.session import plan, render_many, split_derived
    from levr_log.render.views import parse_views
    from levr_log.ui import console, progress

    views = parse_views(camera) if camera else None
    chosen, derived = split_derived(_chosen(sessions, catalog, where))
    if derived and not chosen:
        raise UserError(f"only derived files were given ({', '.join(p.name for p in derived)}); "
                        "render the sessions they were made from")
    if derived:
        console.print(f"skipping {len(derived)} derived file(s) among the inputs (e.g. {derived[0].name}): "
                      "outputs, not sessions", soft_wrap=True)
    jobs, total = plan(chosen, views, out)
    with progress() as bar, _engine(ray, workers) as eng:
        task = bar.add_task("rendering", total=total)
        results = render_many(jobs, progress=lambda n: bar.advance(task, n), engine=eng)
    for r in results:
        frames = ", ".join(f"{n} {k}" for k, n in r.frames.items())
        console.print(f"{r.source.name}: {r.sim_span_s:.1f} s of sim time → {r.output} ({frames}; "
                      f"{r.wall_s:.1f} s wall)", soft_wrap=True)
        for note in r.notes:
            console.print(f"  {note}", soft_wrap=True)


@app.command()
def export(
    sessions: Annotated[list[Path] | None, typer.Argument(help="Session MCAP files; one episode each unless its events say otherwise.")] = None,
    repo_id: Annotated[str, typer.Option("--repo-id", help="Dataset name on the Hub, USER/NAME.")] = ...,
    root: Annotated[Path, typer.Option(help="Directory of the dataset (written via ROOT.partial, renamed when complete).")] = ...,
    preset: Annotated[str, typer.Option(help="Schema: levr (default: + operator hand, provenance), lefranx (the reference's exactly) or joints (lefranx names, only .pos/.vel state: what lerobot-rollout feeds a policy).")] = "levr",
    fps: Annotated[int, typer.Option(help="Rate of the tick grid every feature is sampled on.")] = 30,
    task: Annotated[str, typer.Option(help="Task text for every episode (default: the session's TASK event).")] = "",
    workers: Annotated[int, typer.Option(min=1, help="Sessions exported in parallel processes, merged by LeRobot's tools.")] = 1,
    actions: Annotated[str, typer.Option(help="Action source: retarget (/retarget/*) or commands (/robot/*/command).")] = "retarget",
    params: Annotated[str | None, typer.Option("--params", "-p", help="Retargeting parameters (YAML or shipped name) for sessions without /retarget/*.")] = None,
    retargeted: Annotated[list[Path] | None, typer.Option(help="Derived file(s) from `levr retarget`, one per session (repeatable).")] = None,
    cameras: Annotated[list[Path] | None, typer.Option("--cameras", help="Camera frames from `levr render` for sim sessions (repeatable; paired by source hash). Without one a sim session is rendered on the fly.")] = None,
    environment_state: Annotated[bool, typer.Option("--environment-state", help="Add observation.environment_state, the sim cube's pose from /sim/state (sim sessions only; privileged state, so off by default).")] = False,
    state_only: Annotated[bool, typer.Option("--state-only", help="No camera features: sim sessions are not rendered, nothing is encoded (for state-based policies).")] = False,
    vcodec: Annotated[str, typer.Option(help="Video codec: h264 (default) or libsvtav1 (LeRobot's default, slower).")] = "h264",
    crf: Annotated[int, typer.Option(help="Video quality (lower is better and larger).")] = 23,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing ROOT once the new dataset is complete.")] = False,
    resume: Annotated[bool, typer.Option("--resume", help="Finish an interrupted export (ROOT.partial), reusing finished sessions.")] = False,
    skip_invalid: Annotated[bool, typer.Option("--skip-invalid", help="Leave refused episodes out (listed) instead of stopping.")] = False,
    push_to_hub: Annotated[bool, typer.Option("--push-to-hub", help="Publish with LeRobot's push (no sessions: push ROOT as it is).")] = False,
    private: Annotated[bool, typer.Option("--private", help="Create the Hub repo private.")] = False,
    ray: Annotated[str | None, typer.Option(help=_RAY_HELP + " The shards and their merge run there too.")] = None,
    catalog: Annotated[Path | None, typer.Option(help=_CATALOG_HELP)] = None,
    where: Annotated[str | None, typer.Option(help=_WHERE_HELP)] = None,
) -> None:
    """Export sessions to a LeRobot v3.0 dataset (Parquet + MP4): features aligned on a fixed grid
    with per-feature rules and tolerances, episodes that would need padding refused with the reason,
    LeRobot's own writer, a final validation, provenance in meta/levr_provenance.json.

    Example: levr export sessions/*.mcap --repo-id me/pick_cube --root datasets/pick_cube --workers 2
    Example: levr export s.mcap --retargeted s.retarget.mcap --preset lefranx --repo-id me/x --root out/x
    Example: levr export sim.mcap --cameras sim.cameras.mcap --repo-id me/sim --root datasets/sim
    Example: levr export demos/*.mcap --state-only --environment-state --repo-id me/cube_state --root datasets/cube_state
    Example: levr export --repo-id me/pick_cube --root datasets/pick_cube --push-to-hub
    Example: levr export --catalog catalog.parquet --where "verdict = 'keep' AND task LIKE '%cube%'" --repo-id me/cube --root datasets/cube
    """
    from levr_log.export import Encoding, ExportRequest
    from levr_log.export import export as run_export
    from levr_log.export.hub import push_to_hub as push
    from levr_log.export.report import RichReporter, print_summary
    from levr_log.ui import console

    if catalog is not None or where is not None:
        sessions = _chosen(sessions, catalog, where)
    if sessions:
        result = run_export(ExportRequest(
            sessions=sessions, repo_id=repo_id, root=root, preset=preset, fps=fps, task=task, workers=workers,
            actions=actions, params=params, retargeted=retargeted or (), cameras=cameras or (),
            encoding=Encoding(vcodec=vcodec, crf=crf),
            overwrite=overwrite, resume=resume, skip_invalid=skip_invalid, ray=ray,
            environment_state=environment_state, state_only=state_only,
        ), RichReporter())
        print_summary(result)
    elif not push_to_hub:
        raise UserError("no session files were given (only --push-to-hub works without them)")
    if push_to_hub:
        console.print(f"pushed to {push(root, repo_id, private=private)}")

@app.command("catalog")
def catalog_cmd(
    dirs: Annotated[list[Path], typer.Argument(help="Directories (searched recursively for *.mcap) or files.")],
    out: Annotated[Path, typer.Option(help="The Parquet file to write.")] = Path("catalog.parquet"),
    workers: Annotated[int, typer.Option(min=1, help="Files read in parallel (processes).")] = 1,
    ray: Annotated[str | None, typer.Option(help=_RAY_HELP)] = None,
) -> None:
    """Catalog a corpus: one Parquet row per session and derived file (path, sha256, size, duration,
    embodiment, task, host/operator, dialect, counts, the report's keep/check/discard verdict and its
    reasons, which derived files exist with which parameter hash), for --catalog/--where selections.

    Example: levr catalog sessions/ derived/ --out catalog.parquet

    Example: levr export --catalog catalog.parquet --where "verdict = 'keep'" --repo-id me/x --root datasets/x
    """
    from collections import Counter

    from levr_log.catalog import build_catalog
    from levr_log.ui import console, progress

    with progress() as bar, _engine(ray, workers) as eng:
        task = bar.add_task("cataloguing", total=None)
        rows = build_catalog(dirs, out, eng, progress=lambda n: bar.advance(task, n))
    verdicts = Counter(r["verdict"] for r in rows if r["kind"] == "session")
    bad = [r for r in rows if r["kind"] == "unreadable"]
    said = ", ".join(f"{n} {v}" for v, n in sorted(verdicts.items()))
    console.print(f"{sum(verdicts.values())} sessions ({said}) and {len(rows) - sum(verdicts.values()) - len(bad)} "
                  f"derived files → {out}", soft_wrap=True)
    for r in bad:
        console.print(f"unreadable, catalogued as discard: {r['reasons'][0].removeprefix('unreadable: ')}", soft_wrap=True)


def _engine(ray: str | None, workers: int):
    from levr_log.batch import engine

    return engine(ray=ray, workers=workers)


def _chosen(sessions: list[Path] | None, catalog: Path | None, where: str | None) -> list[Path]:
    """The sessions given, or those of the catalog matching --where (not both)."""
    if catalog is None:
        if where is not None:
            raise UserError("--where selects from a catalog; give --catalog FILE too")
        return sessions or []
    if sessions:
        raise UserError("give session files or --catalog, not both")
    from levr_log.catalog import select_sessions

    return select_sessions(catalog, where)


embodiments_app = typer.Typer(
    help="The robots levr can retarget, simulate and export for, and a check for your own embodiment file.\n\n"
         "Example: levr embodiments\n\nExample: levr embodiments check my_robot.yaml",
    invoke_without_command=True, no_args_is_help=False,
)
app.add_typer(embodiments_app, name="embodiments")


@embodiments_app.callback()
def embodiments(ctx: typer.Context) -> None:
    """List the built-in embodiments (any command's --embodiment takes one of these names or a YAML file).

    Example: levr embodiments
    Example: levr embodiments check my_robot.yaml
    """
    if ctx.invoked_subcommand is not None:
        return
    from levr_log.embodiment import builtin_names, load_embodiment
    from levr_log.ui import print_embodiments

    print_embodiments([load_embodiment(n) for n in builtin_names()])


@embodiments_app.command("check")
def embodiments_check(
    embodiment: Annotated[str, typer.Argument(help="A built-in's name or an embodiment YAML file.")],
    params: Annotated[str | None, typer.Option(help="Retargeting parameters to check the IK with (default: the embodiment's).")] = None,
    samples: Annotated[int, typer.Option(min=10, max=10_000, help="Random joint vectors / poses per check.")] = 100,
) -> None:
    """Check an embodiment before recording with it: limits, Pinocchio vs MuJoCo kinematics, reach,
    IK round trips and tracking, the end effector's targets, the sim scene holding home.

    Exits 1 if any check fails.
    Example: levr embodiments check ur5_allegro
    Example: levr embodiments check ./my_arm.yaml --samples 300
    """
    from levr_log.embodiment import load_embodiment
    from levr_log.retarget import load_params
    from levr_log.retarget.check import check_embodiment
    from levr_log.ui import print_check

    robot = load_embodiment(embodiment)
    rep = check_embodiment(robot, load_params(params) if params else None, samples=samples)
    print_check(rep)
    if not rep.ok:
        raise typer.Exit(1)


def main() -> None:
    try:
        app()
    except UserError as e:
        print(f"levr: {e}", file=sys.stderr)
        sys.exit(e.exit_code)
    except KeyboardInterrupt:
        print("levr: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
