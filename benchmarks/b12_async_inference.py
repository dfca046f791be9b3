"""B12 — remote inference: observation → action latency through LeRobot 0.6's async inference.

The chain of tests/plugins/test_async_inference.py, on loopback, for `--seconds`: `levr serve-robot
--backend sim`, LeRobot's policy server (`python -m lerobot.async_inference.policy_server`, its own
process) and LeRobot's robot client with `--robot.type=levr` (three sim cameras, `joints` state), for a
tiny ACT trained on a levr-exported dataset (or `--policy PATH`).

The client runs in this process — LeRobot's own `RobotClient` class, configured from the same
command-line arguments as `python -m lerobot.async_inference.robot_client` — so that each chunk's
arrival and its first action on the robot are timed where they happen, instead of read back from
logs (the CLI logs no per-chunk timing at its default verbosity). Per action chunk:
- obs→chunk: the observation's capture (LeRobot's `TimedObservation.timestamp`, which the server
  copies to the chunk's first action) → the chunk received by the client (what LeRobot's verbose
  client log calls "network latency": it includes the upload, any wait in the server's queue,
  pre-processing, inference, post-processing and the download);
- obs→action: → the first action of that chunk acknowledged by the robot server (`send_action`
  returned); the client's control loop runs at `--fps`, so this adds up to one control period.
Baseline, same run, same robot and policy: in this process, no gRPC, no second process —
`get_observation()` → the policy server's own `_predict_action_chunk` → `send_action(first)`.
The two alternate in `--blocks` blocks (the machine's load drifts), each side warming up first.

Prints one JSON line per measurement and the result line last (p50/p99 in ms, ratio async/sync).
"""

from __future__ import annotations

import argparse
import os
import pickle
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from benchmarks._common import emitter  # noqa: E402
from tests.fixtures.net import free_port  # noqa: E402

BIN = Path(sys.executable).parent
emit = emitter("b12_async_inference")
_SERVER_TOTAL = re.compile(r"Observation \d+ \| Total time: ([\d.]+)ms")


def wait_port(port: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    import socket

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"{proc.args[0]} exited with {proc.returncode} before listening on {port}")
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.2)
    raise SystemExit(f"nothing listened on {port} within {timeout_s} s")


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(30)


def percentiles(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"n": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 2),
            "p99_ms": round(float(np.percentile(a, 99)), 2), "max_ms": round(float(a.max()), 2)}


def client_args(robot_port: int, policy_port: int, policy: Path, fps: int, chunk: int) -> list[str]:
    """The arguments a lab passes to `python -m lerobot.async_inference.robot_client`."""
    return ["--robot.type=levr", f"--robot.port={robot_port}", "--robot.state=joints",
            f"--server_address=127.0.0.1:{policy_port}", "--policy_type=act",
            f"--pretrained_name_or_path={policy}", "--task=pick the orange cube",
            f"--actions_per_chunk={chunk}", f"--fps={fps}"]


MIN_CHUNKS = 3
MAX_RUN_S = 300.0


def run_async(args: list[str], seconds: float) -> tuple[list[float], list[float], int]:
    """LeRobot's RobotClient for `seconds`; per chunk: obs→chunk and obs→first action (ms)."""
    import draccus
    from lerobot.async_inference.configs import RobotClientConfig
    from lerobot.async_inference.robot_client import RobotClient
    cfg = draccus.parse(RobotClientConfig, args=args)
    to_chunk_ms: list[float] = []
    to_action_ms: list[float] = []
    pending: list[float] = []  # capture time of the latest chunk none of whose actions was performed yet

    class TimedClient(RobotClient):
        def _aggregate_action_queues(self, incoming, aggregate_fn=None):
            t_obs = incoming[0].get_timestamp()  # the server stamps a chunk with its observation's capture
            to_chunk_ms.append((time.time() - t_obs) * 1e3)
            super()._aggregate_action_queues(incoming, aggregate_fn)
            pending[:] = [t_obs]  # the queue now holds only this chunk's actions

        def control_loop_action(self, verbose=False):
            t_obs = pending.pop() if pending else None
            out = super().control_loop_action(verbose)
            if t_obs is not None:
                to_action_ms.append((time.time() - t_obs) * 1e3)
            return out

    client = TimedClient(cfg)
    if not client.start():
        raise SystemExit("the robot client could not reach the policy server")
    receiver = threading.Thread(target=client.receive_actions, daemon=True)
    receiver.start()
    def stop_when_done() -> None:
        # `seconds`, and at least MIN_CHUNKS chunks back (the first is a warm-up): a slow or busy
        # machine gets a longer run, never an empty one; the cap is only a hang guard.
        t0 = time.monotonic()
        while time.monotonic() - t0 < MAX_RUN_S and not client.shutdown_event.is_set():
            if time.monotonic() - t0 >= seconds and len(to_chunk_ms) >= MIN_CHUNKS:
                break
            time.sleep(0.05)
        client.shutdown_event.set()

    threading.Thread(target=stop_when_done, daemon=True).start()
    try:
        client.control_loop(task=cfg.task)
    finally:
        client.stop()
        receiver.join(30)
    return to_chunk_ms[1:], to_action_ms[1:], len(client.action_queue_size)  # the first chunk warms up


class SyncBaseline:
    """The same observation → chunk → first action in this process: the policy server's own compute
    (`PolicyServer._predict_action_chunk`, the policy loaded once), no gRPC, no second process."""

    def __init__(self, args: list[str]) -> None:
        import draccus
        from lerobot.async_inference.configs import PolicyServerConfig, RobotClientConfig
        from lerobot.async_inference.helpers import RemotePolicyConfig, map_robot_keys_to_lerobot_features
        from lerobot.async_inference.policy_server import PolicyServer
        from lerobot.robots import make_robot_from_config
        from lerobot.transport import services_pb2

        self.cfg = cfg = draccus.parse(RobotClientConfig, args=args)
        self.make_robot = lambda: make_robot_from_config(cfg.robot)
        features = map_robot_keys_to_lerobot_features(self.make_robot())  # features need no connection
        self.server = PolicyServer(PolicyServerConfig(fps=cfg.fps))
        spec = RemotePolicyConfig(cfg.policy_type, cfg.pretrained_name_or_path, features, cfg.actions_per_chunk,
                                  cfg.policy_device)

        class _Peer:
            def peer(self) -> str:
                return "in-process"

        self.server.SendPolicyInstructions(services_pb2.PolicySetup(data=pickle.dumps(spec)), _Peer())

    def measure(self, n: int) -> tuple[list[float], list[float]]:
        from lerobot.async_inference.helpers import TimedObservation

        robot = self.make_robot()
        robot.connect()
        try:
            names = list(robot.action_features)
            to_chunk_ms, to_action_ms = [], []
            for k in range(n + 1):
                raw = robot.get_observation()
                raw["task"] = self.cfg.task
                obs = TimedObservation(timestamp=time.time(), observation=raw, timestep=k)
                chunk = self.server._predict_action_chunk(obs)
                t_chunk = time.time()
                robot.send_action({name: chunk[0].get_action()[i].item() for i, name in enumerate(names)})
                t_action = time.time()
                if k:  # the first one after connecting warms up
                    to_chunk_ms.append((t_chunk - obs.get_timestamp()) * 1e3)
                    to_action_ms.append((t_action - obs.get_timestamp()) * 1e3)
            return to_chunk_ms, to_action_ms
        finally:
            robot.disconnect()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="async run length")
    ap.add_argument("--sync-n", type=int, default=30, help="in-process inferences for the baseline")
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--actions-per-chunk", type=int, default=20)
    ap.add_argument("--policy", type=Path, help="an ACT checkpoint (default: train a tiny one, ~30 s)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch CPU threads, for the policy server and the baseline alike (1: on 2 cores the "
                         "client renders three cameras meanwhile, and 2 threads on a busy machine stall)")
    ap.add_argument("--blocks", type=int, default=3, help="alternations of async and in-process blocks")
    ap.add_argument("--quick", action="store_true", help="smoke size: 1 × (3 s async, 2 in-process inferences)")
    a = ap.parse_args()
    if a.quick:
        a.seconds, a.sync_n, a.blocks = 3.0, 2, 1

    with tempfile.TemporaryDirectory(prefix="b12_") as d:
        d = Path(d)
        policy = a.policy
        if policy is None:
            from tests.fixtures.policies import train_tiny_act

            policy = train_tiny_act(d)
        robot_port, policy_port = free_port(), free_port()
        env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": str(a.threads)}
        robot = subprocess.Popen([str(BIN / "levr"), "serve-robot", "--backend", "sim", "--port", str(robot_port)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, env=env)
        server_log = d / "policy_server.out"
        with open(server_log, "w") as out:
            policy_server = subprocess.Popen(
                [str(BIN / "python"), "-m", "lerobot.async_inference.policy_server", "--host=127.0.0.1",
                 f"--port={policy_port}", f"--fps={a.fps}"], stdout=out, stderr=subprocess.STDOUT, env=env, cwd=d)
        cwd = os.getcwd()
        try:
            wait_port(robot_port, robot)
            wait_port(policy_port, policy_server)
            os.chdir(d)  # LeRobot's async loggers write logs/ into the working directory
            args = client_args(robot_port, policy_port, policy, a.fps, a.actions_per_chunk)
            import torch
            from lerobot.utils.import_utils import register_third_party_plugins

            register_third_party_plugins()  # what `python -m ...robot_client` does before parsing
            torch.set_num_threads(a.threads)
            baseline = SyncBaseline(args)
            # Alternate async and in-process blocks, so both see the same machine (its load drifts).
            to_chunk, to_action, server_ms, sync_chunk, sync_action, ticks = [], [], [], [], [], 0
            for _ in range(a.blocks):
                logged = len(server_log.read_text())
                c, act, t = run_async(args, a.seconds / a.blocks)
                to_chunk += c
                to_action += act
                ticks += t
                # The server's compute per chunk, from its log; each block's first chunk warms up.
                server_ms += [float(x) for x in _SERVER_TOTAL.findall(server_log.read_text()[logged:])][1:]
                c, act = baseline.measure(max(1, a.sync_n // a.blocks))
                sync_chunk += c
                sync_action += act
        finally:
            os.chdir(cwd)
            stop(policy_server)
            stop(robot)

    rows = {"async_obs_to_chunk": to_chunk, "async_obs_to_action": to_action,
            "async_server_compute": server_ms, "sync_obs_to_chunk": sync_chunk, "sync_obs_to_action": sync_action}
    stats = {}
    for name, ms in rows.items():
        if not ms:
            raise SystemExit(f"{name}: no samples (the async run was too short?)")
        stats[name] = percentiles(ms)
        emit(measure=name, **stats[name])
    emit(result=True, seconds=a.seconds, blocks=a.blocks, fps=a.fps, actions_per_chunk=a.actions_per_chunk,
         control_ticks=ticks, torch_threads=a.threads, cpu_count=os.cpu_count(), loadavg_1m=round(os.getloadavg()[0], 2),
         async_p50_ms=stats["async_obs_to_action"]["p50_ms"], async_p99_ms=stats["async_obs_to_action"]["p99_ms"],
         sync_p50_ms=stats["sync_obs_to_action"]["p50_ms"], sync_p99_ms=stats["sync_obs_to_action"]["p99_ms"],
         ratio_p50=round(stats["async_obs_to_action"]["p50_ms"] / stats["sync_obs_to_action"]["p50_ms"], 2),
         ratio_p99=round(stats["async_obs_to_action"]["p99_ms"] / stats["sync_obs_to_action"]["p99_ms"], 2))


if __name__ == "__main__":
    main()
