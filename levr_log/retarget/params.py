"""Retargeting parameters: one versioned YAML file per embodiment, validated, hashed.

Every key has a default matching the paper / reference implementation (spec/retargeting.md), so a
file only has to say what it changes; the shipped files spell everything out. Validation is strict
(no unknown keys, no strings where numbers belong, ranges checked) and every problem is one
sentence that names the file and the key. The hash is over the *resolved* parameters (canonical
JSON), so two files that differ only in layout, comments or omitted defaults hash the same, and an
output records exactly what produced it.
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from levr_log import config
from levr_log.config import Strict as _Strict
from levr_log.errors import UserError

PARAMS_DIR = Path(__file__).resolve().parent / "params"
DEFAULT_PARAMS = PARAMS_DIR / "xhand_franka_v3.yaml"  # the built-in Franka + XHand robots name it too
VERSION = 1


class ParamsError(UserError):
    """A parameter file that cannot be used; the message names the file and the key."""


Vec3 = Annotated[tuple[float, ...], Field(min_length=3, max_length=3)]
Pair = Annotated[tuple[float, ...], Field(min_length=2, max_length=2)]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Weights = Annotated[tuple[float, ...], Field(min_length=1, max_length=32)] | None

# What the embodiment owns now (levr_log/embodiment): a parameter file that still names it is told.
config.MOVED.update({
    "arm.home_rad": "belongs to the embodiment (`arm.home_rad` in its YAML; see `levr embodiments`)",
    "arm.neutral_rad": "belongs to the embodiment (`arm.neutral_rad` in its YAML; see `levr embodiments`)",
    "arm.mount": "belongs to the embodiment (`end_effector.mount` in its YAML; see `levr embodiments`)",
})


class ArmWeights(_Strict):
    """J(q) = manipulability·sqrt(det(J Jᵀ)) − neutral·‖W_n(q − q_neutral)‖ − continuity·‖W_c(q − q_prev)‖."""

    manipulability: NonNegative = 1.0
    neutral: NonNegative = 2.0
    continuity: NonNegative = 2.0


class NumericIKParams(_Strict):
    """Tuning of the numerical IK (levr_log/retarget/ik/numeric): damped, joint-limited,
    prioritised Gauss–Newton — position first, then orientation, then posture/continuity."""

    damping: Annotated[float, Field(gt=0, le=1)] = 1e-3
    max_iterations: Annotated[int, Field(ge=1, le=1000)] = 30
    # extra seeded starts on a cold solve: with 16, 0 of 300 random reachable poses were missed on
    # the FER, UR5 and SO-101 (with 8: 1–2 of 300, orientation stuck against a joint limit)
    cold_restarts: Annotated[int, Field(ge=0, le=64)] = 16
    tolerance_mm: Positive = 0.5
    tolerance_deg: Positive = 0.25
    step_limit_rad: Annotated[float, Field(gt=0, le=3)] = 0.5  # per iteration, per joint
    posture_weight: NonNegative = 1e-3  # pull towards the neutral pose, in the null space
    continuity_weight: NonNegative = 1e-2  # pull towards the previous solution, in the null space
    # An arm with fewer than 6 joints cannot follow every orientation: position first, and the
    # orientation as far as it goes (its error is reported, not a hold) up to this many degrees.
    underactuated_orientation_tolerance_deg: Annotated[float, Field(gt=0, le=180)] = 180.0


class ArmParams(_Strict):
    # p_base = M p_vr: the reference's Unity → robot base map (det −1: it flips handedness).
    vr_to_base: tuple[Vec3, Vec3, Vec3] = ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    scale: Annotated[float, Field(gt=0, le=10)] = 1.0
    max_displacement_m: Positive = 0.75
    weights: ArmWeights = ArmWeights()
    # Per-joint weights of the neutral and continuity distances (default: all 1; as many as the arm's joints).
    neutral_joint_weights: Weights = None
    continuity_joint_weights: Weights = None
    # Near-previous q7 search while tracking: sample spacing and how far it may walk per frame.
    track_step_rad: Annotated[float, Field(gt=0, le=0.5)] = 0.02
    track_window_rad: Annotated[float, Field(gt=0, le=3)] = 0.15
    # Cold start (first frame, after a failure or a re-anchor): grid over the q7 range, then refine.
    grid_points: Annotated[int, Field(ge=4, le=256)] = 24
    refine_tol_rad: Annotated[float, Field(gt=0, le=0.1)] = 1e-4
    # GeoFIK candidates whose FK misses the target by more than this are discarded.
    fk_tol_mm: Positive = 0.1
    fk_tol_deg: Positive = 0.05
    limit_margin_rad: NonNegative = 0.02
    # While tracking, GeoFIK candidates that move any joint further than this in one frame are passed
    # over while a nearer one exists: J's neutral term can otherwise flip the arm to another branch
    # in a 2 mm step (0.3–1.4 rad jumps measured on joint-space paths). None: off, as recorded.
    max_joint_step_rad: Annotated[float, Field(gt=0, le=3)] | None = None
    numeric: NumericIKParams = NumericIKParams()
    # Keep the commanded joints within the arm's velocity, acceleration and jerk limits (the
    # embodiment's), synchronised, in the frames' time (levr_log/retarget/limiter.py): what a
    # dataset's `action` holds is then a path the arm can follow.
    within_limits: bool | None = Field(None, json_schema_extra=config.OMIT_NONE)

    @model_validator(mode="after")
    def _check(self) -> ArmParams:
        M = np.array(self.vr_to_base)
        if not np.allclose(M @ M.T, np.eye(3), atol=1e-6):
            raise ValueError("arm.vr_to_base: must be an orthogonal 3×3 matrix (a rotation or a reflection)")
        return self

    @cached_property
    def M(self) -> np.ndarray:
        return np.array(self.vr_to_base, dtype=float)

    def joint_weights(self, which: str, dof: int) -> np.ndarray:
        """The neutral or continuity joint weights for an arm with `dof` joints (a ParamsError if the
        file gave another number)."""
        w = getattr(self, f"{which}_joint_weights")
        if w is None:
            return np.ones(dof)
        if len(w) != dof:
            raise ParamsError(f"arm.{which}_joint_weights has {len(w)} values, but the arm has {dof} joints")
        return np.asarray(w, dtype=float)


class GripperParams(_Strict):
    """Thumb–index distance of the (scaled) human hand → gripper opening, linear between these."""

    closed_dist_m: NonNegative = 0.02
    open_dist_m: Positive = 0.09
    filter_alpha: Annotated[float, Field(gt=0, le=1)] = 0.6

    @model_validator(mode="after")
    def _check(self) -> GripperParams:
        if self.open_dist_m <= self.closed_dist_m:
            raise ValueError("gripper.open_dist_m: must be larger than gripper.closed_dist_m")
        return self


class OneEuroParams(_Strict):
    """The One-Euro filter (Casiez et al., CHI 2012) on the hand's joint targets: a low-pass whose
    cut-off rises with the speed, so a still hand loses its jitter and a fast one little lag."""

    min_cutoff_hz: Positive = 2.0
    beta: NonNegative = 10.0  # cut-off growth (Hz) per rad/s of filtered joint speed
    d_cutoff_hz: Positive = 5.0  # of the speed estimate


class PinchClosureParams(_Strict):
    """After the DexPilot solve, each pinched thumb–finger pair is closed by a few Gauss–Newton
    steps over the joints of those two fingers only (the others keep their solution): minimise
    ‖tip_thumb − tip_finger‖² + weight_pose ‖q − q_dexpilot‖² (q in rad)."""

    iterations: Annotated[int, Field(ge=1, le=20)] = 8
    weight_pose: Annotated[float, Field(gt=0, le=1.0)] = 1e-6  # m²/rad²: a 1 cm gap outweighs 10 rad² of change


class HandParams(_Strict):
    # Landmarks are scaled by this before the vectors are formed (the reference used 1.05).
    scale: Annotated[float, Field(gt=0, le=5)] = 1.05
    # "svd": wrist frame from landmarks 0/5/9 (the reference); "local": the app's wrist-local axes.
    wrist_frame: Literal["svd", "local"] = "svd"
    # "auto": compensate the little finger only when the message says `pinky_shifted`.
    pinky_compensation: Literal["auto", "on", "off"] = "auto"
    pinky_extension_range_m: Pair = (0.03, 0.10)
    pinky_gamma_range: Pair = (1.2, 2.2)
    # DexPilot adaptive references (distances in metres, on the scaled human hand).
    project_dist_m: Positive = 0.03
    escape_dist_m: Positive = 0.03
    finger_pair_dist_m: Positive = 0.03
    eta1_m: Positive = 1e-4
    eta2_m: Positive = 3e-2
    weight_free: NonNegative = 1.0
    weight_thumb_pinch: NonNegative = 200.0
    weight_finger_pinch: NonNegative = 400.0
    # wrist → fingertip vectors; None: dex-retargeting's rule, the number of vectors (15 for five
    # fingers, 10 for four)
    weight_wrist: NonNegative | None = None
    huber_delta_m: Positive = 0.03
    regularization: NonNegative = 4e-3
    # Tighter than dex-retargeting's 1e-6: per frame never worse than it (see dexpilot.py).
    ftol_abs: Annotated[float, Field(gt=0, le=1e-2)] = 1e-8
    max_evaluations: Annotated[int, Field(ge=1, le=10_000)] = 200
    # One EMA on the optimiser output: q̃ = α q + (1 − α) q̃_prev (unless `one_euro` is set).
    filter_alpha: Annotated[float, Field(gt=0, le=1)] = 0.6
    limit_margin_rad: NonNegative = 0.01
    # -- retargeting quality beyond DexPilot (docs/retargeting.md); each off while absent ----------
    # Per-finger landmark scales, thumb first, on top of `scale` (one operator's calibration:
    # `levr calibrate`); the paper's pinky heuristic is the special case of a longer little finger.
    finger_scales: list[Annotated[float, Field(gt=0, le=5)]] | None = Field(None, json_schema_extra=config.OMIT_NONE)
    pinch_closure: PinchClosureParams | None = Field(None, json_schema_extra=config.OMIT_NONE)
    one_euro: OneEuroParams | None = Field(None, json_schema_extra=config.OMIT_NONE)
    # Rate-limit the commanded joints to the hand's velocity and acceleration limits (the embodiment's).
    within_limits: bool | None = Field(None, json_schema_extra=config.OMIT_NONE)

    @model_validator(mode="after")
    def _check(self) -> HandParams:
        if self.escape_dist_m < self.project_dist_m:
            raise ValueError("hand.escape_dist_m: must be at least hand.project_dist_m (it is the release threshold)")
        lo, hi = self.pinky_extension_range_m
        if not 0 <= lo < hi:
            raise ValueError("hand.pinky_extension_range_m: must be [low, high] with 0 <= low < high")
        return self


class RetargetParams(_Strict):
    version: Literal[1]
    name: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\-]+$")]
    description: str = ""
    side: Literal["right", "left"] = "right"
    clutch_on_left_fist: bool = True
    arm: ArmParams = ArmParams()
    hand: HandParams = HandParams()
    gripper: GripperParams = GripperParams()

    def canonical_json(self) -> str:
        return config.canonical_json(self)

    @cached_property
    def hash(self) -> str:
        """sha256 of the canonical JSON of the resolved parameters."""
        return config.content_hash(self)

    def to_yaml(self) -> str:
        """The resolved parameters as YAML (loading it gives the same hash)."""
        import yaml

        return yaml.safe_dump(config.dump(self), sort_keys=True, default_flow_style=None)


def shipped_params() -> list[Path]:
    return sorted(PARAMS_DIR.glob("*.yaml"))


def resolve_params_path(spec: str | os.PathLike[str]) -> Path:
    """A path, or the name of a shipped parameter set (e.g. `xhand_franka_smooth`)."""
    path = Path(spec)
    if path.exists():
        return path
    for p in shipped_params():
        if str(spec) in (p.stem, p.name):
            return p
    names = ", ".join(p.stem for p in shipped_params())
    raise ParamsError(f"{path}: no such parameter file (shipped parameter sets: {names})")


def load_params(spec: str | os.PathLike[str] = DEFAULT_PARAMS) -> RetargetParams:
    path = resolve_params_path(spec)
    if path.is_dir():
        raise ParamsError(f"{path}: is a directory, not a parameter file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ParamsError(f"{path}: cannot be read ({e.__class__.__name__})") from None
    return parse_params(text, source=str(path))


def parse_params(text: str, source: str = "<params>") -> RetargetParams:
    data = config.load_yaml(text, source, ParamsError)
    if not isinstance(data, dict):
        raise ParamsError(f"{source}: must be a YAML mapping of parameters (starting with `version: {VERSION}`)")
    if "version" not in data:
        raise ParamsError(f"{source}: missing key 'version' (this levr reads version {VERSION})")
    if data["version"] != VERSION:
        raise ParamsError(f"{source}: 'version' is {data['version']!r}, but this levr reads version {VERSION}")
    return config.validate(RetargetParams, data, source, ParamsError)
