"""Parameter files: shipped sets, defaults, hashing, and one clear sentence per mistake."""

from __future__ import annotations

import textwrap

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from levr_log.errors import UserError
from levr_log.retarget.params import (
    ParamsError,
    RetargetParams,
    load_params,
    parse_params,
    shipped_params,
)


def test_shipped_sets_load_and_differ():
    names = {p.stem for p in shipped_params()}
    assert {"xhand_franka", "xhand_franka_smooth"} <= names
    a, b = load_params("xhand_franka"), load_params("xhand_franka_smooth")
    assert a.hash != b.hash
    assert b.arm.weights.continuity > a.arm.weights.continuity
    assert b.hand.filter_alpha < a.hand.filter_alpha


def test_the_default_file_spells_out_the_code_defaults():
    # A file with only version+name must mean the same as the shipped reference set (the recorded
    # configuration; levr's default set is xhand_franka_v3, which changes the arm and the hand).
    shipped = load_params("xhand_franka")
    minimal = RetargetParams(version=1, name=shipped.name, description=shipped.description)
    assert minimal.hash == shipped.hash


def test_reference_values_from_the_spec():
    p = load_params("xhand_franka")
    assert p.arm.M.tolist() == [[0, 0, 1], [-1, 0, 0], [0, 1, 0]]
    assert p.arm.max_displacement_m == 0.75
    from levr_log.embodiment import load_embodiment

    assert load_embodiment("franka_xhand").home_arm.tolist() == [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, -0.9]
    assert (p.arm.weights.manipulability, p.arm.weights.neutral, p.arm.weights.continuity) == (1, 2, 2)
    h = p.hand
    assert (h.project_dist_m, h.escape_dist_m, h.eta1_m, h.eta2_m) == (0.03, 0.03, 1e-4, 0.03)
    assert (h.weight_free, h.weight_thumb_pinch, h.weight_finger_pinch, h.weight_wrist) == (1, 200, 400, None)
    assert (h.huber_delta_m, h.regularization, h.filter_alpha) == (0.03, 4e-3, 0.6)


def test_hash_ignores_layout_comments_and_spelled_out_defaults():
    compact = parse_params("version: 1\nname: x\nhand: {filter_alpha: 0.5}\n")
    verbose = parse_params(textwrap.dedent("""
        # a comment
        version: 1
        name: x
        side: right
        hand:
          filter_alpha: 5.0e-1
          weight_wrist: null
    """))
    assert compact.hash == verbose.hash
    assert parse_params("version: 1\nname: x\nhand: {filter_alpha: 0.51}\n").hash != compact.hash


def test_exponent_floats_without_a_dot_are_numbers():
    # YAML 1.1 reads `1e-4` as a string; parameter files are full of them.
    p = parse_params("version: 1\nname: x\nhand: {eta1_m: 2e-4, ftol_abs: 1e-7}\n")
    assert p.hand.eta1_m == 2e-4 and p.hand.ftol_abs == 1e-7


@settings(max_examples=60, deadline=None)
@given(alpha=st.floats(0.01, 1.0), weight=st.floats(0.0, 1000.0), scale=st.floats(0.1, 5.0),
       side=st.sampled_from(["left", "right"]))
def test_resolved_yaml_round_trips_to_the_same_hash(alpha, weight, scale, side):
    p = RetargetParams.model_validate({"version": 1, "name": "r", "side": side,
                                       "hand": {"filter_alpha": alpha, "weight_wrist": weight, "scale": scale}})
    again = parse_params(p.to_yaml())
    assert again == p
    assert again.hash == p.hash


@pytest.mark.parametrize(
    "text,expected",
    [
        ("version: 1\nname: x\narm:\n  weigths: {neutral: 1}\n", "unknown key 'arm.weigths' (did you mean 'weights'?)"),
        ("version: 1\nname: x\nbogus: 3\n", "unknown key 'bogus'"),
        ("version: 1\nname: x\nhand: {filter_alpha: fast}\n", "'hand.filter_alpha' must be a valid number"),
        ("version: 1\nname: x\nhand: {filter_alpha: 1.5}\n", "'hand.filter_alpha' must be less than or equal to 1"),
        ("version: 1\nname: x\nhand: {weight_wrist: -1}\n", "'hand.weight_wrist' must be greater than or equal to 0"),
        ("version: 1\nname: x\narm: {grid_points: 8.5}\n", "'arm.grid_points' must be a valid integer"),
        ("version: 1\nname: x\narm: {home_rad: [0, 0, 0]}\n", "key 'arm.home_rad' belongs to the embodiment"),
        ("version: 1\nname: x\narm: {mount: {xyz_m: [0, 0, 0]}}\n", "key 'arm.mount' belongs to the embodiment (`end_effector.mount`"),
        ("version: 1\nname: x\narm: {numeric: {dampign: 0.1}}\n", "unknown key 'arm.numeric.dampign' (did you mean 'damping'?)"),
        ("version: 1\nname: x\nside: up\n", "'side' must be 'right' or 'left'"),
        ("version: 1\nname: x\nhand: {wrist_frame: mano}\n", "'hand.wrist_frame' must be 'svd' or 'local'"),
        ("version: 1\nname: x\narm: {vr_to_base: [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}\n", "arm.vr_to_base: must be an orthogonal"),
        ("version: 1\nname: x\nhand: {project_dist_m: 0.05, escape_dist_m: 0.03}\n", "hand.escape_dist_m: must be at least"),
        ("version: 1\nname: x\nhand: {scale: .nan}\n", "'hand.scale' must be a finite number"),
        ("version: 2\nname: x\n", "'version' is 2, but this levr reads version 1"),
        ("name: x\n", "missing key 'version'"),
        ("version: 1\n", "missing key 'name'"),
        ("- 1\n- 2\n", "must be a YAML mapping"),
        ("version: 1\nname: [unclosed\n", "is not valid YAML at line"),
    ],
)
def test_bad_parameter_files_give_one_sentence_naming_the_key(text, expected, tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ParamsError) as e:
        load_params(path)
    msg = str(e.value)
    assert expected in msg
    assert msg.startswith(str(path))
    assert "\n" not in msg
    assert isinstance(e.value, UserError)


def test_missing_file_names_the_shipped_sets(tmp_path):
    with pytest.raises(ParamsError, match="no such parameter file .*xhand_franka_smooth"):
        load_params(tmp_path / "nope.yaml")


def test_parameters_serialise_with_their_hash_inputs_only():
    p = load_params("xhand_franka")
    data = yaml.safe_load(p.to_yaml())
    assert data["version"] == 1 and data["name"] == "xhand_franka"
    assert "hash" not in data
