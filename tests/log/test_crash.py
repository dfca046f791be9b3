"""A recorder killed with SIGKILL loses at most the last second, whatever the data rate."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

from levr_log.log import LogError, SessionReader, topics
from levr_log.log.recover import recover

CHILD = textwrap.dedent(
    """
    import sys, time
    from levr_log.log import SessionWriter, topics
    from levr_log.log.pb import levr_pb2 as pb
    w = SessionWriter(sys.argv[1], metadata={"levr.session": {"kind": "crash-test"}},
                      attachments={"params.yaml": b"a: 1\\n"})
    print("ready", flush=True)
    i = 0
    while True:  # low rate, no cameras: the case that used to leave a 0-byte file
        t = time.time_ns()
        w.write(topics.SESSION_EVENTS, pb.SessionEvent(kind=pb.SessionEvent.NOTE, text=str(i)), t)
        print(i, t, flush=True)  # what was written when, on the child's own timeline
        i += 1
        time.sleep(0.02)
    """
)


def test_sigkill_loses_at_most_one_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    # Killed after 150 writes (~3 s), counted, not slept for: a busy machine's child runs slower.
    reported = []
    while not reported or int(reported[-1][0]) < 150:
        reported.append(proc.stdout.readline().split())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    # The last write it reported: the loss is measured on the child's timeline (a starved child
    # writes less, and this test's reader may lag behind it).
    reported += [line.split() for line in proc.stdout.read().splitlines()]
    written, last_written_ns = max((int(x[0]) + 1, int(x[1])) for x in reported if len(x) == 2)

    try:
        SessionReader([path])
        raise AssertionError("a killed recorder's file has no footer; the reader must say so")
    except LogError as e:
        assert "truncated" in str(e) and "levr recover" in str(e)

    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    with SessionReader([fixed]) as r:
        texts = [int(m.msg.text) for m in r.messages([topics.SESSION_EVENTS])]
        last = max(m.log_time_ns for m in r.messages())
        meta = r.files[0].metadata()
        params = r.files[0].attachment("params.yaml")
    assert texts == list(range(len(texts))), "recovered messages must be a gap-free prefix"
    assert last_written_ns - last <= 1_000_000_000, f"lost {(last_written_ns - last) / 1e9:.2f} s"
    assert report.messages == len(texts) >= 0.5 * written
    assert meta["levr.session"]["kind"] == "crash-test" and params == b"a: 1\n"
