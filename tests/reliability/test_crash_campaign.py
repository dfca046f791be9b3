"""The SIGKILL campaign, short and seeded: a few kills of each writing command at random moments, each
judged as in benchmarks/b9_crash.py (tests/reliability/crash_campaign.py): what a kill leaves is complete
and byte for byte the uninterrupted run's output, or visibly incomplete (`.partial`, an INCOMPLETE export
that `--resume` finishes into the reference dataset, a capture that `levr recover` brings back to within
1 s of the kill). The full campaign (>= 50 kills per command, and `--resume` after the export kills) is
`make soak`'s.

The offline commands run on the synthetic session (tests/fixtures/sessions.py) to spare a live reference
run; the live ones on `levr serve-robot --backend sim` and `levr sim-quest`.
"""

from __future__ import annotations

import pytest

from tests.reliability.crash_campaign import MAX_LOSS_S, Campaign, Tally

# Kills while recording (after the file exists) unless marked as landing during start-up.
LIVE_KILLS = {"capture": [False, True], "teleop": [False]}
OFFLINE_KILLS = {"retarget": 2, "render": 1, "export": 1, "replay": 2}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    with Campaign(tmp_path_factory.mktemp("crash"), seed=16, say=lambda _: None) as camp:
        camp.prepare(live_session=False)
        yield camp


def _assert_all_survived(tally: Tally) -> None:
    assert tally.tried and tally.survived == tally.tried, tally.lost


@pytest.mark.parametrize("command", list(LIVE_KILLS))
def test_a_killed_live_recording_recovers_to_within_a_second(campaign, command):
    out = campaign.work / command
    out.mkdir()
    tally = Tally()
    for i, starting in enumerate(LIVE_KILLS[command]):
        k = campaign.kill_live(command, out / f"k{i}.mcap", starting=starting)
        tally.add(k)
        if not starting:  # its file existed when it was killed: the promise is really checked
            assert k.state.startswith("recovered"), k
            assert k.loss_s is not None and k.loss_s <= MAX_LOSS_S, k
    _assert_all_survived(tally)


@pytest.mark.parametrize("command", list(OFFLINE_KILLS))
def test_a_killed_offline_command_leaves_nothing_that_looks_finished(campaign, command):
    if command == "export":
        # Judged as in the campaign (a published dataset must be the reference, a ds.partial must not look
        # like one), but without the `--resume` that b9 runs after its kills: a third LeRobot run (~30 s).
        out = campaign.work / "export"
        tally = Tally()
        for _ in range(OFFLINE_KILLS[command]):
            tally.add(campaign.kill_offline(command, out))
    else:
        tally = campaign.run(command, OFFLINE_KILLS[command])
    _assert_all_survived(tally)
