import os
import signal

import pytest

# MuJoCo picks its GL backend when first imported; headless machines need EGL.
os.environ.setdefault("MUJOCO_GL", "egl")
# One intra-op thread for torch (the lerobot-* CLIs the tests run inherit it): the two test workers
# keep both cores busy, and two OpenMP threads wait on each other whenever one loses its core (a
# training step went from 0.17 s to 3 s beside one other process here).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

# A shell that starts `make test` in the background leaves SIGINT ignored, and an ignored signal is
# inherited by every process a test starts: the tests that stop a `levr` command with Ctrl-C would then
# see it run on. Python's own handler is not inherited across exec, so the children start as a terminal's would.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Hypothesis's profile (derandomised, no database, no deadline) and the guard that holds every property
# test to it; loaded before any test module is imported, so each @settings(...) inherits the profile.
pytest_plugins = ["tests.hypothesis_profiles", "pytester"]


@pytest.fixture
def sim_server():
    """levr's sim robot server on a free port (tests/plugins overrides it with a `levr serve-robot` process)."""
    from levr_log.robot import build_server  # imported here so the MUJOCO_GL default above comes first

    s = build_server("sim", port=0).start()
    yield s
    s.close()


@pytest.fixture(autouse=True)
def _scheduling_left_as_found():
    """A test must not leave this process's main thread in another scheduling class: franky's Robot
    once made it SCHED_FIFO 99, every thread started afterwards inherited that, and on this kind of
    machine runnable FIFO threads were then starved outright — the suite hung in a later test."""
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    yield
    after = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    if after != before:
        os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
        pytest.fail(f"the test left the main thread's scheduling at policy {after[0]}, priority {after[1]}")
