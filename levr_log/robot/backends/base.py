"""What the control loop needs from a robot, and the registry of backends by name.

A backend is a config dataclass registered by name beside its class (`@register_backend`).
Every call comes from the control-loop thread, once per period.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from levr_log.embodiment import Robot
from levr_log.errors import UserError
from levr_log.robot.limits import JointLimits


@dataclass(slots=True)
class Reading:
    """Measured state of arm and hand at one control tick."""

    q: np.ndarray  # (arm_dof,) rad
    dq: np.ndarray  # (arm_dof,) rad/s
    tau: np.ndarray  # (arm_dof,) N·m
    T_base_ee: np.ndarray  # (4, 4) flange pose in the base frame, m
    hand_q: np.ndarray  # (n,) rad
    hand_dq: np.ndarray
    hand_effort: np.ndarray
    t_ns: int  # backend clock of the sample (monotonic-like)


class Pacer:
    """A hardware backend's period on the host clock: `wait()` sleeps until the next period starts;
    fallen far behind (a slow host or bus), it re-anchors instead of bursting to catch up."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.next = time.monotonic()

    def reset(self) -> None:
        self.next = time.monotonic()

    def wait(self) -> None:
        self.next += self.period_s
        delay = self.next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.1:
            self.next = time.monotonic()


@dataclass(frozen=True)
class BackendConfig:
    """Base of every backend's config; `name` picks the class from the registry."""

    name: ClassVar[str] = ""


class Backend(ABC):
    """One robot (arm + optional hand) stepped by the control loop at `rate_hz`."""

    rate_hz: float = 1000.0
    effort_unit: str = "Nm"  # of hand_effort
    # True when the device runs its own jerk-limited loop (franky): the control loop then hands
    # it targets (`set_arm_target`) instead of 1 kHz setpoints.
    smooths_arm: ClassVar[bool] = False
    # True when `step` advances simulated time without waiting (so the loop paces it).
    simulated: ClassVar[bool] = False

    # The embodiment this backend drives (`levr embodiments`); HELLO reports it so a client can
    # refuse to retarget for another robot. Empty: the backend does not say.
    embodiment_name: str = ""

    @property
    @abstractmethod
    def hand_dof(self) -> int: ...

    @property
    def arm_dof(self) -> int:
        return 7  # a Franka's; a backend for another arm says its own

    @abstractmethod
    def limits(self) -> tuple[JointLimits, JointLimits]:
        """(arm, hand) position limits of this robot, with default v/a/j."""

    @abstractmethod
    def start(self) -> Reading:
        """Connect and return the measured state; the arm must be held there."""

    @abstractmethod
    def command(self, q_arm: np.ndarray, dq_arm: np.ndarray, q_hand: np.ndarray, dq_hand: np.ndarray) -> None:
        """This tick's setpoints (position and its velocity, for feed-forward)."""

    def set_arm_target(self, q_arm: np.ndarray | None, slow: bool = False) -> None:  # noqa: B027
        """Only for `smooths_arm` backends: a new target (None: controlled stop)."""

    def motion_status(self) -> tuple[bool, str | None]:
        """Only for `smooths_arm` backends: (the device's own motion is still running, why it aborted
        the motion if it did)."""
        return False, None

    def apply_limits(self, arm: JointLimits) -> None:  # noqa: B027
        """Only for `smooths_arm` backends: the v/a/j limits their own generator must keep."""

    @abstractmethod
    def step(self) -> Reading:
        """Advance one period (simulate it, or wait for the device's next tick) and read."""

    def sim_qpos(self) -> np.ndarray | None:
        return None

    def sim_time_ns(self) -> int:
        """Simulated time since the scene's reset (simulated backends only)."""
        return 0

    def scene_xml(self) -> str | None:
        """The MJCF a simulated backend runs (what a renderer needs to draw its state)."""
        return None

    def close(self) -> None:  # noqa: B027 — most backends have nothing to release
        pass


class EmbodiedBackend(Backend):
    """A backend whose joints, limits and name are an embodiment's (`self.robot`)."""

    robot: Robot

    @property
    def embodiment_name(self) -> str:
        return self.robot.name

    @property
    def hand_dof(self) -> int:
        return self.robot.ee_dof

    @property
    def arm_dof(self) -> int:
        return self.robot.arm_dof

    def limits(self) -> tuple[JointLimits, JointLimits]:
        return self.robot.arm_limits, self.robot.ee_limits


_REGISTRY: dict[str, tuple[type[BackendConfig], Callable[[BackendConfig], Backend]]] = {}


def register_backend(config_cls: type[BackendConfig]):
    """Class decorator: `@register_backend(SimConfig) class SimBackend(Backend)`."""

    def wrap(cls: type[Backend]) -> type[Backend]:
        _REGISTRY[config_cls.name] = (config_cls, cls)
        return cls

    return wrap


def backend_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def make_backend(name: str, **options: object) -> Backend:
    """A backend by registry name; options go to its config dataclass."""
    _load_builtin()
    if name not in _REGISTRY:
        raise UserError(f"unknown robot backend {name!r}; choose one of {', '.join(sorted(_REGISTRY))}")
    config_cls, cls = _REGISTRY[name]
    known = set(config_cls.__dataclass_fields__)
    config = config_cls(**{k: v for k, v in options.items() if k in known and v is not None})
    return cls(config)


def _load_builtin() -> None:
    # Importing the folders runs their @register_backend; optional SDKs are imported lazily inside.
    from levr_log.robot.backends import franka, lerobot, sim, xhand  # noqa: F401
