"""B7 — hand retargeting quality: pinches that close, motion the hand can follow, per-operator scale.

Synthetic operators (levr's parametric hand) make the thumb touch each finger in turn, then grasp,
at 70 Hz with tracking noise and glitches (a fingertip landmark thrown 3 cm for one frame now and
then), with hands 15 % smaller, average and 15 % larger. Each is retargeted onto the XHand with the
reference parameters (`xhand_franka`: DexPilot + EMA, the baseline measured in the same run) and
with `xhand_franka_v2` (pinch closure, One-Euro filter, velocity/acceleration limits), both without
and with a per-operator calibration (`levr calibrate` on the operator's open flat hand). Printed per
operator and set: pinch closure (robot thumb–finger distance while pinched, median/p95), fingertip-
vector error, frames over the hand's velocity limit, jitter, the filter's delay on motion within
the limits (the lag maximising the cross-correlation of commanded and unfiltered joints), ms/frame.

Targets (issue 18): closure median ≤ 5 mm, ≥ 99 % of frames within the velocity limits, delay ≤ 1
frame, fingertip error no worse than DexPilot's (or the trade-off in numbers).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._common import emitter  # noqa: E402
from levr_log.embodiment import load_embodiment  # noqa: E402
from levr_log.log import topics  # noqa: E402
from levr_log.retarget import RetargetPipeline, load_params  # noqa: E402
from levr_log.retarget.calibrate import calibrate  # noqa: E402
from levr_log.retarget.metrics import MetricsAccumulator  # noqa: E402
from tests.fixtures.operators import CALIBRATION_WINDOW_S, RATE_HZ, write_session  # noqa: E402

emit = emitter("b7_hand_quality")


def run(session: Path, params, robot) -> tuple[dict, float]:
    from levr_log.log import LogFile

    pipe = RetargetPipeline(params, robot)
    acc = MetricsAccumulator(robot.ee_limits.v_max)
    raw, cmd, per_finger = [], [], None
    t0 = time.process_time()
    with LogFile(session) as f:
        for m in f.messages([topics.VR_RIGHT_HAND]):
            outs = dict(pipe.step(m.topic, m.msg, m.log_time_ns))
            acc.add(outs[topics.RETARGET_ARM], outs[topics.RETARGET_HAND])
            h = outs[topics.RETARGET_HAND]
            raw.append(list(h.raw_position))
            per_finger = per_finger or [[] for _ in h.pinched]
            for k, (d, on) in enumerate(zip(h.pinch_distance_mm, h.pinched, strict=True)):
                if on:
                    per_finger[k].append(d)
            cmd.append(list(h.position))
    ms = (time.process_time() - t0) * 1e3 / max(1, len(cmd))
    m = acc.finish()
    return {"closure_median_mm": m.pinch_closure_mm_median,
            "closure_median_mm_by_finger": [float(np.median(x)) if x else None for x in per_finger or []], "closure_p95_mm": m.pinch_closure_mm_p95,
            "fingertip_error_mm": m.fingertip_error_mm_mean, "over_velocity_limit_frac": m.hand_over_velocity_limit_frac,
            "jitter_rad": m.hand_jitter_rad, "velocity_peak_rad_s": m.hand_velocity_peak,
            "delay_frames": delay_frames(np.array(raw), np.array(cmd), robot.ee_limits.v_max),
            "ms_per_frame": ms}, ms


def delay_frames(raw: np.ndarray, cmd: np.ndarray, v_max: np.ndarray, max_lag: int = 6) -> float:
    """Median over joints of the lag (frames) maximising the correlation of the commanded and the
    unfiltered joint trajectory, over the stretches where the unfiltered motion stays within the
    velocity limits (the lag of a saturating limit is not the filter's delay)."""
    v = np.abs(np.diff(raw, axis=0)) * RATE_HZ
    ok = np.concatenate([[True], (v <= v_max).all(axis=1)])
    lags = []
    for j in range(raw.shape[1]):
        a, b = raw[ok, j] - raw[ok, j].mean(), cmd[ok, j] - cmd[ok, j].mean()
        if a.std() < 1e-4:
            continue
        scores = [float(a[: len(a) - k] @ b[k:]) for k in range(max_lag + 1)]
        lags.append(int(np.argmax(scores)))
    return float(np.median(lags)) if lags else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--quick", action="store_true", help="one operator (average hand)")
    ap.add_argument("--sets", nargs="*", default=["xhand_franka", "xhand_franka_v2"])
    args = ap.parse_args()
    robot = load_embodiment("franka_xhand")
    scales = (1.0,) if args.quick else (0.85, 1.0, 1.15)
    lines = []
    with tempfile.TemporaryDirectory() as d:
        for k, s in enumerate(scales):
            session = write_session(Path(d) / f"op{k}.mcap", s, seed=k)
            for name in args.sets:
                base = load_params(name)
                for calibrated in (False, True):
                    params = calibrate(session, base, robot, *CALIBRATION_WINDOW_S).params if calibrated else base
                    r, _ = run(session, params, robot)
                    emit(operator_hand_scale=s, params=name, calibrated=calibrated, **r)
                    lines.append(f"B7 hand ×{s:.2f} {name}{' +calibration' if calibrated else ''}: closure "
                                 f"{r['closure_median_mm']:.1f} mm median (p95 {r['closure_p95_mm']:.1f}; by finger "
                                 f"{'/'.join(f'{x:.1f}' for x in r['closure_median_mm_by_finger'])}), fingertip error "
                                 f"{r['fingertip_error_mm']:.1f} mm, {100 * (1 - r['over_velocity_limit_frac']):.1f} % of frames "
                                 f"within the velocity limits (peak {r['velocity_peak_rad_s']:.1f} rad/s), jitter "
                                 f"{r['jitter_rad']:.4f} rad, delay {r['delay_frames']:.0f} frames, {r['ms_per_frame']:.2f} ms/frame")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
