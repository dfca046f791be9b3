"""Arm actions a robot cannot follow: frame-to-frame steps faster than the joints' velocity limits.

A step from frame k−1 to k is a jump when some joint moves further than its velocity limit (the
embodiment's, rad/s) allows in the time between the two frames, with 10 % slack for timestamp
jitter. A branch flip of the arm IK (0.3–1.4 rad in one 14 ms frame) is one; so is any target path
no robot can follow. Pure numpy: `levr retarget`'s summary, `levr report` and `levr info` all use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SLACK = 1.1


@dataclass(frozen=True)
class Jumps:
    frames: int  # steps over the limit
    steps: int  # steps looked at (consecutive frames with increasing time)
    max_step_rad: float  # the largest single-joint step of all, jump or not
    worst_ratio: float  # the largest step / what the limit allows in its time
    worst_joint: int  # the joint of that step (-1 if none)
    times_ns: np.ndarray  # when each jump happened (the later frame's time)

    def sentence(self, names: tuple[str, ...] = (), start_ns: int = 0) -> str:
        """One line a lab reads: how many, how far, when."""
        if not self.frames:
            return f"no arm step over the velocity limit ({self.steps} steps, largest {self.max_step_rad:.3f} rad)"
        joint = names[self.worst_joint] if 0 <= self.worst_joint < len(names) else f"joint {self.worst_joint}"
        when = ", ".join(f"{(t - start_ns) / 1e9:.2f}" for t in self.times_ns[:5])
        more = f" and {self.frames - 5} more" if self.frames > 5 else ""
        return (f"{self.frames} of {self.steps} arm steps jump over the velocity limit (largest "
                f"{self.max_step_rad:.3f} rad, {self.worst_ratio:.0f}× what {joint} can do) at {when} s{more}")


def find_jumps(t_ns: np.ndarray, q: np.ndarray, v_max: np.ndarray, slack: float = SLACK) -> Jumps:
    """Jumps in a joint trajectory: `t_ns` [n] (ns), `q` [n, joints] (rad), `v_max` [joints] (rad/s)."""
    t = np.asarray(t_ns, np.int64)
    q = np.asarray(q, float)
    if q.ndim != 2 or len(q) < 2 or q.shape[1] == 0:
        return Jumps(0, 0, 0.0, 0.0, -1, np.zeros(0, np.int64))
    dt = np.diff(t) / 1e9
    ok = dt > 0  # equal log times carry no velocity
    step = np.abs(np.diff(q, axis=0))[ok]
    allowed = np.asarray(v_max, float)[None, :] * dt[ok, None] * slack
    ratio = step / allowed
    over = (ratio > 1.0).any(axis=1)
    if not step.size:
        return Jumps(0, 0, 0.0, 0.0, -1, np.zeros(0, np.int64))
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return Jumps(int(over.sum()), int(ok.sum()), float(step.max()), float(ratio[k, j]) * slack, int(j),
                 t[1:][ok][over])


def session_jumps(path) -> str | None:
    """The sentence for a file's own `/retarget/arm` (a teleop session's live targets, or a derived
    file), against its embodiment's velocity limits; None when it has none or they cannot be read."""
    from levr_log.embodiment.session import session_embodiment
    from levr_log.errors import UserError
    from levr_log.log import LogFile, topics

    try:
        with LogFile(path) as lf:
            if topics.RETARGET_ARM not in lf.topics:
                return None
            robot = session_embodiment(lf)
            rows = [(m.log_time_ns, list(m.msg.position)) for m in lf.messages([topics.RETARGET_ARM])]
            start = lf.start_ns
    except UserError:
        return None
    q = [p for _, p in rows]
    if not q or any(len(p) != robot.arm_dof for p in q):
        return None
    j = find_jumps(np.array([t for t, _ in rows], np.int64), np.array(q), robot.arm_limits.v_max)
    return j.sentence(tuple(robot.arm_joints), start)
