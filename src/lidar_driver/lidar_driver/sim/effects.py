"""Sensor and target effects beyond the paper's noise model (issue 14 item 7), with the magnitudes
measured on real sensors (docs/lidar_driver_sim.md, "Sensor effects").

Per sensor (``SensorEffects``, applied to each turn after the paper's noise, eq. 1-3):

* incidence-angle noise: extra range std ``incidence_noise * tan(alpha)`` (alpha = angle between
  the ray and the surface normal, from the local slope of the true ranges, capped at 80°);
* mixed pixels: at a silhouette edge (consecutive true ranges ``edge_jump`` apart, or a return next
  to no return) the background-side sample reads, with probability ``mixed_pixel_prob``, a range
  uniformly between the foreground and the background (no return behind: up to 0.5 m beyond);
* range bias and scale: d' = (1 + range_scale) d + range_bias;
* quantisation: d' = step * round(d / step) with the step of the range band (``quantisation``:
  (upper bound, step) pairs; RPLIDAR A3: 1 / 2 / 4 / 8 mm below 0.52 / 2.17 / 4.5 m / beyond);
* copied edge samples (angle-compensating drivers): at the trailing edge of every object in
  acquisition order the last foreground sample is copied into the next 2-3 bins (``copied_edge``).

Per walker (``LegOutline``): elliptic shins (semi-axes r sqrt(q) along the leg's heading, r / sqrt(q)
across: the area of the circle) and trousers (an outline ``trouser_gap`` wider, its semi-axes and
centre wobbling at a few Hz).  The truth stays the shin centre.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

A3_QUANTISATION: tuple[tuple[float, float], ...] = ((0.52, 0.001), (2.17, 0.002), (4.5, 0.004), (math.inf, 0.008))
"""RPLIDAR A3 range steps (m) below each upper bound (m), measured on real recordings."""


@dataclass(frozen=True)
class SensorEffects:
    """One sensor's effects; the defaults change nothing."""

    mixed_pixel_prob: float = 0.0
    copied_edge: tuple[int, int] = (0, 0)
    range_bias: float = 0.0
    range_scale: float = 0.0
    quantisation: tuple[tuple[float, float], ...] = ()
    incidence_noise: float = 0.0
    edge_jump: float = 0.05

    def problem(self) -> str | None:
        """Why these effects are invalid, or None."""
        lo, hi = self.copied_edge
        checks = [
            (0.0 <= self.mixed_pixel_prob <= 1.0, f"mixed_pixel_prob must be in [0, 1], got {self.mixed_pixel_prob}"),
            (0 <= lo <= hi <= 10, f"copied_edge must be 0 <= min <= max <= 10 bins, got {self.copied_edge}"),
            (abs(self.range_bias) <= 0.2, f"range_bias must be within +-0.2 m, got {self.range_bias}"),
            (abs(self.range_scale) <= 0.05, f"range_scale must be within +-5 %, got {self.range_scale}"),
            (all(step > 0 for _, step in self.quantisation), "quantisation steps must be > 0"),
            (self.incidence_noise >= 0.0, f"incidence_noise must be >= 0, got {self.incidence_noise}"),
            (self.edge_jump > 0.0, f"edge_jump must be > 0, got {self.edge_jump}"),
        ]
        return next((msg for ok, msg in checks if not ok), None)

    @property
    def active(self) -> bool:
        """Whether any effect is switched on."""
        return self != SensorEffects(edge_jump=self.edge_jump)


@dataclass(frozen=True)
class LegOutline:
    """What the rays hit instead of a circle of the leg radius: an ellipse of axis ratio ``axis_ratio``
    (major axis along the leg's heading), or trousers ``trouser_gap`` wider, wobbling by
    ``wobble`` (relative semi-axes, and centre offset in m) at ``wobble_hz``."""

    axis_ratio: float = 1.0
    trouser_gap: float = 0.0
    wobble: float = 0.0
    wobble_hz: float = 3.0

    def problem(self) -> str | None:
        """Why this outline is invalid, or None."""
        checks = [
            (1.0 <= self.axis_ratio <= 2.0, f"axis_ratio must be in [1, 2], got {self.axis_ratio}"),
            (0.0 <= self.trouser_gap <= 0.1, f"trouser_gap must be in [0, 0.1] m, got {self.trouser_gap}"),
            (0.0 <= self.wobble <= 0.2, f"wobble must be in [0, 0.2], got {self.wobble}"),
            (0.0 < self.wobble_hz <= 20.0, f"wobble_hz must be in (0, 20], got {self.wobble_hz}"),
        ]
        return next((msg for ok, msg in checks if not ok), None)

    def reach(self, radius: float) -> float:
        """Largest distance of the outline from the shin's centre (m), over all times: the
        longest semi-axis of :meth:`ellipses` grown by the wobble, plus the wobble's centre shift."""
        r = radius + self.trouser_gap
        return r * math.sqrt(self.axis_ratio) * (1.0 + self.wobble) + self.wobble * r

    def ellipses(self, centres: np.ndarray, headings: np.ndarray, radius: float, t: np.ndarray,
                 leg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per time: centre (n, 2), semi-axes (n, 2) along / across the heading, and the heading (n,)."""
        r = radius + self.trouser_gap
        along = np.full(t.shape, r * math.sqrt(self.axis_ratio))
        across = np.full(t.shape, r / math.sqrt(self.axis_ratio))
        centre = np.asarray(centres, dtype=float)
        if self.wobble > 0.0:
            phase = 2 * math.pi * self.wobble_hz * t + 1.7 * leg
            along = along * (1.0 + self.wobble * np.sin(phase))
            across = across * (1.0 - self.wobble * np.sin(phase))
            shift = self.wobble * r * np.sin(0.71 * phase + 0.4)
            centre = centre + shift[:, None] * np.column_stack((np.cos(headings), np.sin(headings)))
        return centre, np.column_stack((along, across)), headings


def ray_ellipse_distances(origins: np.ndarray, directions: np.ndarray, centres: np.ndarray, axes: np.ndarray,
                          angles: np.ndarray) -> np.ndarray:
    """(n,) distance along each unit ray to its own ellipse (centre (n, 2), semi-axes (n, 2) along
    ``angles`` (n,) and across); inf = miss.  The ray, mapped into the frame where the ellipse is the
    unit circle, keeps its parameter: |o' + t d'|^2 = 1."""
    c, s = np.cos(angles), np.sin(angles)
    rel = origins - centres
    o = np.column_stack(((c * rel[:, 0] + s * rel[:, 1]) / axes[:, 0], (-s * rel[:, 0] + c * rel[:, 1]) / axes[:, 1]))
    d = np.column_stack(((c * directions[:, 0] + s * directions[:, 1]) / axes[:, 0],
                         (-s * directions[:, 0] + c * directions[:, 1]) / axes[:, 1]))
    a = np.sum(d * d, axis=1)
    b = np.sum(o * d, axis=1)
    cc = np.sum(o * o, axis=1) - 1.0
    disc = b * b - a * cc
    with np.errstate(invalid="ignore"):
        root = np.sqrt(disc)
        near, far = (-b - root) / a, (-b + root) / a
        t = np.where(near > 1e-9, near, np.where(far > 1e-9, far, np.inf))
    return np.where(np.isfinite(disc) & (disc >= 0.0), t, np.inf)


def _edges(true_ranges: np.ndarray, jump: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices i of silhouette edges between samples i and i+1 (a range step over ``jump`` and over
    4 times the neighbouring steps, so a steep surface is no edge, and not onto a far sample with no
    return beyond it: a grazing rim; or a return next to none), and whether sample i is the foreground."""
    r = true_ranges
    a, b = r[:-1], r[1:]
    fa, fb = np.isfinite(a), np.isfinite(b)
    with np.errstate(invalid="ignore"):
        d = np.abs(np.where(fa & fb, b - a, np.inf))
        around = np.maximum(np.concatenate(([0.0], d[:-1])), np.concatenate((d[1:], [0.0])))
        around = np.where(np.isfinite(around), around, 0.0)
        near_first = np.where(fa & fb, a < b, fa)
        step = fa & fb & (d > jump) & (d > 4.0 * around)
    # a step whose far sample has no return beyond it is the grazing rim of one surface (the rim's
    # silhouette is that return / no-return transition), not an edge between two surfaces
    k = np.arange(a.size)
    beyond = np.where(near_first, k + 2, k - 1)
    inside = (beyond >= 0) & (beyond < r.size)
    rim = inside & ~np.isfinite(r[np.clip(beyond, 0, r.size - 1)])
    idx = np.flatnonzero((step & ~rim) | (fa != fb))
    return idx, near_first[idx]


def incidence_tan(true_ranges: np.ndarray, bearing_step: float) -> np.ndarray:
    """tan of the incidence angle from the local slope of the true range profile: tan(alpha) =
    |dr/dphi| / r (central differences; edges and misses give 0), capped at tan 80°."""
    r = np.asarray(true_ranges, dtype=float)
    out = np.zeros_like(r)
    if r.size < 3:
        return out
    with np.errstate(invalid="ignore"):
        slope = np.abs(r[2:] - r[:-2]) / (2.0 * abs(bearing_step))
        tan = slope / r[1:-1]
    ok = np.isfinite(tan) & (np.abs(r[2:] - r[:-2]) < 0.1)
    out[1:-1] = np.where(ok, np.minimum(tan, math.tan(math.radians(80.0))), 0.0)
    return out


def apply_sensor_effects(true_ranges: np.ndarray, measured: np.ndarray, effects: SensorEffects,
                         bearing_step: float, range_min: float, range_max: float,
                         rng: np.random.Generator) -> np.ndarray:
    """One turn's reported ranges: ``measured`` (the paper's noise and dropouts applied to
    ``true_ranges``, in acquisition order) with ``effects`` added; inf outside [range_min, range_max]."""
    r = np.array(measured, dtype=float)
    true = np.asarray(true_ranges, dtype=float)
    n = r.size
    draws = rng.random((3, n))
    if effects.incidence_noise > 0.0:
        r = r + effects.incidence_noise * incidence_tan(true, bearing_step) * rng.standard_normal(n)
    idx, near_first = _edges(true, effects.edge_jump)
    if effects.mixed_pixel_prob > 0.0 and idx.size:
        hit = draws[0, idx] < effects.mixed_pixel_prob
        fg = np.where(near_first, idx, idx + 1)[hit]
        bg = np.where(near_first, idx + 1, idx)[hit]
        far = np.where(np.isfinite(true[bg]), true[bg], true[fg] + 0.5)
        r[bg] = true[fg] + draws[1, bg] * (far - true[fg])
    finite = np.isfinite(r)
    r[finite] = (1.0 + effects.range_scale) * r[finite] + effects.range_bias
    if effects.quantisation:
        bounds = np.array([b for b, _ in effects.quantisation])
        steps = np.array([s for _, s in effects.quantisation])
        k = np.minimum(np.searchsorted(bounds, np.where(finite, r, 0.0), side="right"), len(steps) - 1)
        r[finite] = np.round(r[finite] / steps[k[finite]]) * steps[k[finite]]
    lo, hi = effects.copied_edge
    if hi > 0 and idx.size:
        trailing = idx[near_first]                 # foreground at i, background from i + 1 on
        counts = lo + (draws[2, trailing] * (hi - lo + 1)).astype(int).clip(0, hi - lo)
        source = r.copy()
        for i, c in zip(trailing, counts):
            if np.isfinite(source[i]):
                r[i + 1:min(i + 1 + c, n)] = source[i]
    with np.errstate(invalid="ignore"):
        bad = ~(r >= range_min) | ~(r <= range_max)
    return np.where(bad, np.inf, r)


# ---------------------------------------------------------------- presets
@dataclass(frozen=True)
class Effects:
    """A choice of effects for a whole scenario: noise levels for every sensor, per-sensor effects
    (bias and scale drawn per sensor within +-``range_bias_max`` / +-``range_scale_max``), the legs'
    outline.  None keeps the scenario's value."""

    range_noise_per_m: float | None = None
    angle_noise_deg: float | None = None
    mixed_pixel_prob: float = 0.0
    copied_edge: tuple[int, int] = (0, 0)
    range_bias_max: float = 0.0
    range_scale_max: float = 0.0
    quantisation: tuple[tuple[float, float], ...] = ()
    incidence_noise: float = 0.0
    axis_ratio: float = 1.0
    trouser_gap: float = 0.0
    wobble: float = 0.0

    def sensor_effects(self, rng: np.random.Generator) -> SensorEffects:
        """One sensor's effects, its bias and scale drawn uniformly within the bounds."""
        return SensorEffects(mixed_pixel_prob=self.mixed_pixel_prob, copied_edge=self.copied_edge,
                             range_bias=float(rng.uniform(-1, 1) * self.range_bias_max),
                             range_scale=float(rng.uniform(-1, 1) * self.range_scale_max),
                             quantisation=self.quantisation, incidence_noise=self.incidence_noise)

    def outline(self) -> LegOutline | None:
        """The legs' outline, None for plain circles."""
        if self.axis_ratio == 1.0 and self.trouser_gap == 0.0 and self.wobble == 0.0:
            return None
        return LegOutline(axis_ratio=self.axis_ratio, trouser_gap=self.trouser_gap, wobble=self.wobble)


EFFECT_PRESETS: dict[str, Effects] = {
    "none": Effects(),
    "paper": Effects(range_noise_per_m=0.001, angle_noise_deg=0.001),
    # the independent simulator's realistic set and the RPLIDAR A3's measured conventions
    "realistic": Effects(range_noise_per_m=0.0015, angle_noise_deg=0.05, mixed_pixel_prob=0.3, copied_edge=(2, 3),
                         range_bias_max=0.010, range_scale_max=0.002, quantisation=A3_QUANTISATION,
                         incidence_noise=0.002, axis_ratio=1.15),
    "rplidar_a3": Effects(range_noise_per_m=0.0022, angle_noise_deg=0.09, copied_edge=(2, 3),
                          quantisation=A3_QUANTISATION),
    "ydlidar_x4": Effects(range_noise_per_m=0.01, angle_noise_deg=0.05),
    "trousers": Effects(trouser_gap=0.02, wobble=0.08),
}

SWITCHES = {
    "range_noise": "range_noise_per_m", "angle_noise": "angle_noise_deg", "mixed_pixels": "mixed_pixel_prob",
    "copied_edge": "copied_edge", "bias": "range_bias_max", "scale": "range_scale_max",
    "quantisation": "quantisation", "incidence": "incidence_noise", "ellipse": "axis_ratio",
    "trousers": "trouser_gap", "wobble": "wobble",
}
"""Names of the individual switches (``--effect NAME=VALUE``) and the Effects field each sets."""


def parse_effects(preset_name: str, switches: list[str]) -> Effects:
    """A preset with switches NAME=VALUE on top: numbers; copied_edge=MIN-MAX (bins); quantisation=a3,
    none, or a fixed step in m.  Bad input raises ValueError naming it."""
    if preset_name not in EFFECT_PRESETS:
        raise ValueError(f"unknown effects preset {preset_name!r}; choose one of {sorted(EFFECT_PRESETS)}")
    eff = EFFECT_PRESETS[preset_name]
    for item in switches:
        name, sep, value = item.partition("=")
        if not sep or name not in SWITCHES:
            raise ValueError(f"--effect {item!r}: expected NAME=VALUE with NAME one of {sorted(SWITCHES)}")
        try:
            parsed: object
            if name == "copied_edge":
                lo, _, hi = value.partition("-")
                parsed = (int(lo), int(hi or lo))
            elif name == "quantisation":
                parsed = (A3_QUANTISATION if value == "a3" else () if value == "none"
                          else ((math.inf, float(value)),))
            else:
                parsed = float(value)
        except ValueError:
            raise ValueError(f"--effect {item!r}: bad value for {name}") from None
        fields: dict[str, Any] = {SWITCHES[name]: parsed}
        eff = dataclasses.replace(eff, **fields)
    problem = SensorEffects(eff.mixed_pixel_prob, eff.copied_edge, eff.range_bias_max, eff.range_scale_max,
                            eff.quantisation, eff.incidence_noise).problem()
    outline = eff.outline()
    problem = problem or (outline.problem() if outline is not None else None)
    if problem:
        raise ValueError(f"effects rejected: {problem}")
    return eff
