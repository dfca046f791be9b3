"""Tracking error between commanded targets and measured joints, per joint (RMS and max)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrackingError:
    names: tuple[str, ...]
    rms_rad: np.ndarray
    max_rad: np.ndarray
    samples: int

    def group(self, names) -> tuple[float, float]:
        """(worst RMS, worst max) over the named joints (e.g. an embodiment's arm joints)."""
        wanted = set(names)
        m = np.array([n in wanted for n in self.names], dtype=bool)
        if not m.any() or not self.samples:
            return 0.0, 0.0
        return float(self.rms_rad[m].max()), float(self.max_rad[m].max())

    def as_dict(self) -> dict:
        return {"samples": self.samples, "joints": {n: {"rms_rad": float(r), "max_rad": float(x)}
                                                   for n, r, x in zip(self.names, self.rms_rad, self.max_rad,
                                                                      strict=True)}}


class TrackingAccumulator:
    """Collects (commanded, measured) rows; the statistics are computed once, vectorised."""

    def __init__(self, names: tuple[str, ...], capacity: int = 1024) -> None:
        self.names = names
        self._err = np.empty((capacity, len(names)))
        self._n = 0

    def add(self, commanded: np.ndarray, measured: np.ndarray) -> None:
        if self._n == len(self._err):
            self._err = np.concatenate([self._err, np.empty_like(self._err)])
        np.subtract(measured, commanded, out=self._err[self._n])
        self._n += 1

    def result(self) -> TrackingError:
        e = np.abs(self._err[:self._n])
        if not self._n:
            z = np.zeros(len(self.names))
            return TrackingError(self.names, z, z.copy(), 0)
        return TrackingError(self.names, np.sqrt((e * e).mean(axis=0)), e.max(axis=0), self._n)
