"""Measured distances between cylinder positions: the one thing that fixes the
range scale common to all sensors.

The joint GLS holds the reference sensor's range scale at 0, so the scene it
solves is (1 + kappa) times the true one, kappa the reference's scale error;
with a cylinder alone kappa is known only from its prior (joint_gls.common_scale).
A distance D between positions i and j, measured with a tape or laid out on the
floor (sd sigma_D), is seen in the solved scene as d = ||c_i - c_j||, so

    D = d (1 - kappa) + e,   e ~ N(0, sigma_D^2)          (first order in kappa)

is a measurement of kappa.  It joins the Gaussian of (sensor parameters, kappa,
d) -- d's covariance with the sensor parameters from the solve's information
matrix (joint_gls.GlsStep.apply_inverse) -- as one Kalman update, which moves
kappa, and with it every translation, by what the lengths say, and shrinks the
covariance to what they leave.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_LENGTH_SD = 0.001
"""m: a distance between two floor marks measured with a tape."""


@dataclass(frozen=True)
class KnownDistance:
    """Positions ``first`` and ``second`` (their indices, as calibrate_bag prints them)
    stood ``length`` m apart, measured with standard deviation ``sd``."""

    first: int
    second: int
    length: float
    sd: float = DEFAULT_LENGTH_SD

    def problem(self) -> str | None:
        """Why the distance cannot be used, or None."""
        if self.first == self.second:
            return f"positions {self.first} and {self.second} are the same position"
        if not (math.isfinite(self.length) and self.length > 0):
            return f"length {self.length} m must be > 0"
        if not (math.isfinite(self.sd) and self.sd > 0):
            return f"sd {self.sd} m must be > 0"
        return None


def parse_known_distance(text: str, name: str = "--known-distance") -> KnownDistance:
    """``I:J:METRES[:SD_METRES]`` -> KnownDistance; ValueError naming ``name``, the text and
    what is expected."""
    parts = text.split(":")
    try:
        if len(parts) not in (3, 4):
            raise ValueError
        first, second = int(parts[0]), int(parts[1])
        length = float(parts[2])
        sd = float(parts[3]) if len(parts) == 4 else DEFAULT_LENGTH_SD
    except ValueError:
        raise ValueError(f"{name} {text!r}: expected I:J:METRES[:SD_METRES] (positions I and J "
                         "as the calibration prints them, e.g. 0:3:2.500)") from None
    known = KnownDistance(first, second, length, sd)
    why = known.problem()
    if why:
        raise ValueError(f"{name} {text!r}: {why}")
    return known


@dataclass(frozen=True)
class LengthEvidence:
    """The measured distances as the solved scene shows them: ``solved`` (L,) = d,
    ``given`` (L,) = D and ``sd`` (L,) = sigma_D, with the covariance of d with the
    sensor parameters ``cross`` (P, L) and among themselves ``among`` (L, L)."""

    solved: np.ndarray
    given: np.ndarray
    sd: np.ndarray
    cross: np.ndarray
    among: np.ndarray


def length_update(mean: np.ndarray, covariance: np.ndarray, kappa_weights: np.ndarray, lengths: LengthEvidence
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(mean, covariance) of the Gaussian over (the P sensor parameters, kappa last)
    after the measurements D_l = d_l (1 - kappa) + e_l (module docstring), with
    kappa = ``kappa_weights`` . parameters + a prior share independent of d
    (joint_gls.common_scale), so that cov(kappa, d) = kappa_weights . cross: the
    state is extended by d, updated once, and d is dropped again."""
    p = mean.size - 1
    n = lengths.solved.size
    big = np.zeros((p + 1 + n, p + 1 + n))
    big[:p + 1, :p + 1] = covariance
    cross = np.vstack([lengths.cross, kappa_weights @ lengths.cross])
    big[:p + 1, p + 1:] = cross
    big[p + 1:, :p + 1] = cross.T
    big[p + 1:, p + 1:] = lengths.among
    k_hat = mean[p]
    h = np.zeros((n, p + 1 + n))
    h[:, p] = -lengths.solved
    h[:, p + 1:] = (1.0 - k_hat) * np.eye(n)
    innovation = lengths.given - lengths.solved * (1.0 - k_hat)
    s = h @ big @ h.T + np.diag(lengths.sd ** 2)
    gain = big @ h.T @ np.linalg.inv(s)
    x = np.concatenate([mean, lengths.solved]) + gain @ innovation
    cov = big - gain @ h @ big
    cov = 0.5 * (cov + cov.T)
    return x[:p + 1], cov[:p + 1, :p + 1]
