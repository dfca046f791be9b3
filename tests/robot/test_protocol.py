"""The wire format: every line round-trips, and any text parses or fails with a ProtocolError."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.robot import protocol as P

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def vec(n: int):
    return st.lists(finite, min_size=n, max_size=n).map(np.array)


def close6(a, b) -> bool:  # %.6f keeps 6 decimals
    return np.allclose(np.asarray(a), np.asarray(b), rtol=0, atol=5.1e-7)


@given(vec(7), vec(7), vec(16))
def test_state_round_trip(q, dq, t):
    T = t.reshape(4, 4)
    s = P.parse_state(P.ArmState(q, dq, T).line())
    assert close6(s.q, q) and close6(s.dq, dq) and close6(s.T_base_ee, T)


def test_state_is_column_major():
    T = np.arange(16.0).reshape(4, 4)
    line = P.ArmState(np.zeros(7), np.zeros(7), T).line()
    nums = [float(x) for x in line.split()[15:]]
    assert nums[:4] == [0.0, 4.0, 8.0, 12.0]  # first column first (libfranka layout)


@given(st.integers(0, 20).flatmap(lambda n: st.tuples(vec(n), vec(n), vec(n))))
def test_hand_state_round_trip(v):
    q, dq, e = v
    s = P.parse_hand_state(P.HandState(q, dq, e).line(), len(q))
    assert close6(s.q, q) and close6(s.dq, dq) and close6(s.effort, e)


@given(st.integers(0, 2**40), st.integers(0, 2**62), vec(7), vec(7), vec(7), vec(16), vec(12), vec(12), vec(12))
@settings(max_examples=50)
def test_stream_round_trip(tick, t_ns, q, dq, tau, t, hq, hdq, he):
    s = P.StreamSample(tick, t_ns, q, dq, tau, t.reshape(4, 4), hq, hdq, he)
    r = P.parse_stream(s.line(), 12)
    assert (r.tick, r.t_ns) == (tick, t_ns)
    for a, b in ((r.q, q), (r.dq, dq), (r.tau, tau), (r.T_base_ee, t.reshape(4, 4)), (r.hand_q, hq),
                 (r.hand_dq, hdq), (r.hand_effort, he)):
        assert close6(a, b)


@given(vec(7), vec(7), vec(12), vec(12))
def test_limits_round_trip(a0, a1, h0, h1):
    r = P.parse_limits(P.Limits(a0, a1, h0, h1).line(), 12)
    assert close6(r.arm_min, a0) and close6(r.arm_max, a1) and close6(r.hand_min, h0) and close6(r.hand_max, h1)


@given(st.integers(0, 30), st.integers(1, 5000), st.sampled_from(["sim", "franka", "xhand"]), st.booleans(),
       st.frozensets(st.sampled_from(P.CAPS)))
def test_hello_round_trip(hand_dof, rate, backend, auth, caps):
    info = P.ServerInfo(1, 7, hand_dof, float(rate), backend, auth, caps)
    assert P.parse_hello(info.line()) == info


def test_reference_hello_reply_means_reference_mode():
    info = P.parse_hello("ERROR Unknown command")
    assert not info.extended and info.hand_dof == 0 and not info.caps


@given(st.sampled_from(["SET_POSITION", "MOVE_TO_START", "SET_HAND", "SET_ALL"]), st.data())
def test_request_round_trip(cmd, data):
    n = P.value_count(cmd, 12)
    v = data.draw(vec(n))
    r = P.parse_request(P.request_line(cmd, v), 12)
    assert r.command == cmd and close6(r.values, v)
    if cmd == "SET_ALL":
        assert close6(r.arm(), v[:7]) and close6(r.hand(), v[7:])


@given(st.sampled_from(["clamped", ""]), st.lists(st.sampled_from(["fer_joint1", "fer_joint4", "right_hand_mid_joint1"]),
                                                 min_size=1, max_size=3, unique=True))
def test_ok_round_trip(_, names):
    assert P.parse_ok(P.Ok(tuple(names)).line()).clamped == tuple(names)
    assert P.parse_ok("OK").clamped == ()


@given(st.text(max_size=300))
def test_any_text_parses_or_is_a_protocol_error(text):
    try:
        P.parse_request(text, 12)
    except P.ProtocolError as e:
        assert str(e) and "\n" not in str(e)
        assert str(e).isascii()  # the reason goes back on an ASCII wire


@given(st.binary(max_size=6000))
def test_any_bytes_parse_or_are_a_protocol_error(raw):
    try:
        P.parse_request(raw, 12)
    except P.ProtocolError as e:
        # Once, a non-ASCII byte inside a number put U+FFFD in the reason, and the server's ASCII
        # reply raised UnicodeEncodeError and killed the connection's thread.
        assert str(e).isascii()


def test_a_non_ascii_byte_is_shown_in_the_reason():
    with pytest.raises(P.ProtocolError) as e:
        P.parse_request(b"SET_POSITION 0 -0.\xb784716 0 0 0 0 0", 12)
    assert str(e.value) == r"not a number: '-0.\\xb784716'"


@pytest.mark.parametrize(("line", "reason"), [
    ("SET_POSITION 1 2 3 4 5 6", "wrong count: SET_POSITION takes 7 numbers, got 6"),
    ("SET_POSITION 0 0 0 abc 0 0 0", "not a number: 'abc'"),
    ("SET_POSITION 0 0 0 nan 0 0 0", "not finite: nan at position 3"),
    ("SET_POSITION 0 0 0 -inf 0 0 0", "not finite: -inf at position 3"),
    ("SET_POSITION 0 0 0 1e999 0 0 0", "not finite: 1e999 at position 3"),
    ("SET_POSITION 0 0 0 0,5 0 0 0", "not a number: '0,5'"),
    ("SET_POSITION 0 0 0 1_0 0 0 0", "not a number: '1_0'"),
    ("SET_HAND 1 2", "wrong count: SET_HAND takes 12 numbers, got 2"),
    ("SUBSCRIBE 0", "bad rate: SUBSCRIBE takes a rate above 0 Hz, got 0"),
    ("SUBSCRIBE 100 0", "bad rate: SUBSCRIBE takes a sim rate above 0 Hz, got 0"),
    ("SUBSCRIBE 1 2 3", "wrong count: SUBSCRIBE takes 1 or 2 numbers, got 3"),
    ("GET_STATE extra", "wrong count: GET_STATE takes 0 numbers, got 1"),
    ("get_state", "Unknown command"),
    ("", "Unknown command"),
    ("HELLO", "wrong count: HELLO takes 1 word, got 0"),
])
def test_refusal_reasons(line, reason):
    with pytest.raises(P.ProtocolError) as e:
        P.parse_request(line, 12)
    assert str(e.value) == reason


def test_numbers_accept_any_finite_decimal():
    r = P.parse_request("SET_POSITION 1 -2.5 +.5 3. 1e-3 -2E+2 0", 12)
    assert r.values.tolist() == [1.0, -2.5, 0.5, 3.0, 0.001, -200.0, 0.0]


def test_too_long_bytes_are_refused():
    with pytest.raises(P.ProtocolError, match="line too long"):
        P.parse_request(b"SET_POSITION " + b"1 " * 3000, 12)


def test_error_reply_raises_with_its_reason():
    with pytest.raises(P.ProtocolError, match="^out of limits: x$"):
        P.parse_ok("ERROR out of limits: x")


def test_sim_qpos_round_trip():
    q = np.linspace(-1, 1, 26)
    assert close6(P.parse_sim_qpos(P.sim_qpos_line(q)), q)
    with pytest.raises(P.ProtocolError, match="wrong count"):
        P.parse_sim_qpos("SIM_QPOS 3 1 2")


@given(st.integers(0, 2**40), st.integers(0, 2**62), st.integers(-2**62, 2**62), st.integers(0, 2**62),
       st.integers(0, 40).flatmap(vec))
@settings(max_examples=50)
def test_sim_round_trip(tick, sim_ns, t_ns, host_ns, qpos):
    r = P.parse_sim(P.SimSample(tick, sim_ns, t_ns, host_ns, qpos).line())
    assert (r.tick, r.sim_ns, r.t_ns, r.host_ns) == (tick, sim_ns, t_ns, host_ns) and close6(r.qpos, qpos)


@pytest.mark.parametrize("line", ["SIM", "SIM 1 2 3 4 2 0.5", "SIM x 2 3 4 1 0.5", "SIM 1 2 3 4 1 nan", "STREAM 1 2"])
def test_bad_sim_lines_are_protocol_errors(line):
    with pytest.raises(P.ProtocolError):
        P.parse_sim(line)


def test_sim_scene_round_trip_and_integrity():
    xml = "<mujoco>\n  <worldbody/>\n</mujoco>\n"
    line = P.sim_scene_line(xml)
    assert "\n" not in line and P.parse_sim_scene(line) == xml
    tampered = line[:-4] + ("AAAA" if not line.endswith("AAAA") else "BBBB")
    with pytest.raises(P.ProtocolError):
        P.parse_sim_scene(tampered)
