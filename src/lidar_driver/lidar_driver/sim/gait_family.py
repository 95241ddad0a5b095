"""A family of walkers built from the foot and the shank, with walkway truth.

Each leg is a chain of segments on the floor plan: stance (heel strike ->
foot flat -> heel rise -> toe off), swing, standing (postural sway) and pivot
(both feet turn on the floor).  Per segment the model gives the ankle's
floor position, the ankle height z and the shank's sagittal angle theta
(from vertical, positive with the knee ahead of the ankle) in the leg's
heading psi; the shin centre at the scan height h is

    shin = ankle_xy + (h - z) * tan(theta) * (cos psi, sin psi)        (1)

Stance: the foot pivots about the heel until foot flat (heel rocker), is flat
until heel rise, then pivots about the metatarsal heads until toe off (forefoot
rocker; Perry & Burnfield 2010, ch. 3); theta follows a rate profile over the
stance (``SHAPES``: a sharp minimum, a plateau, two minima).  Swing: a quintic
Hermite per channel between the neighbouring stances' states (position,
rate, acceleration), plus a toe-clearance lift and an outward arc.  The
resulting shin track is sampled every ``GRID_DT`` and interpolated by a C2
cubic spline: that spline is the truth (positions and velocities).

Truth per stance (``Footfall``): initial contact (FC) time, foot off (FO)
time, the footprint (the heel at FC: what an instrumented walkway measures),
the shin centre at FC, its bout and turn flag; ``spans()`` labels the time
into walking bouts, turns and standing.  Gait parameters, their sources:
docs/walker_family.md.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from lidar_driver.sim.walker import SIDES, Contact, Stance, StepTruth, steps_from_contacts

SHIN_HEIGHT = 0.30
GRID_DT = 0.002
WALK_RATIO = 0.0060
"""Step length / cadence, m per (step/min), constant over ordinary speeds (Sekiya & Nagasaki 1998)."""
ANKLE_HEIGHT = 0.08
ANKLE_AHEAD = 0.015
"""Ankle joint centre ahead of the heel centre (m); the heel rocker pivots about the heel centre."""
MTP_AHEAD = 0.16
"""Metatarsal heads ahead of the heel centre (m): the forefoot rocker's pivot."""
FOOT_FLAT = 0.20
HEEL_RISE = 0.50
"""Foot flat and heel rise as fractions of stance (Perry: 12 % and 31 % of a 62 % stance)."""
SWAY_FRONTAL = 0.006
"""Outward shift of the stance shin at mid-stance (m): the pelvis sway carried by the frontal shank tilt."""
INITIATION_STEP = 0.6
TERMINATION_STEP = 0.8
"""First and last regular step, as fractions of the steady step length."""

SHAPES: dict[str, tuple[tuple[float, float], ...]] = {
    # (fraction of stance, relative shank angular rate): the stance shapes of the family.  The shank is
    # nearly still at heel strike, rotates forward in the loading response, and its rate peaks in pre-swing
    # and falls towards toe off (its forward rotation peaks near toe off)
    "sharp": ((0.0, 0.25), (0.1, 1.1), (0.33, 0.06), (0.55, 0.9), (0.75, 1.9), (0.9, 1.8), (1.0, 0.8)),
    "plateau": ((0.0, 0.25), (0.1, 0.8), (0.2, 0.3), (0.62, 0.3), (0.75, 1.2), (0.88, 2.2), (1.0, 0.8)),
    "double": ((0.0, 0.25), (0.08, 1.4), (0.17, 0.1), (0.32, 0.9), (0.5, 0.12), (0.7, 1.6), (0.88, 1.9),
               (1.0, 0.8)),
}


def cadence_for_speed(speed: float) -> float:
    """Steps/min at ``speed`` m/s with a constant walk ratio W: v = W c^2 / 60."""
    return math.sqrt(60.0 * speed / WALK_RATIO)


def step_length_for_speed(speed: float) -> float:
    """Step length (m) at ``speed`` m/s with a constant walk ratio: L = sqrt(60 v W)."""
    return math.sqrt(60.0 * speed * WALK_RATIO)


def stance_fraction_for_speed(speed: float) -> float:
    """Stance share of the gait cycle, falling linearly with speed (67 % at 0.4 m/s, 57 % at 1.8 m/s)."""
    return float(np.clip(0.70 - 0.07 * speed, 0.55, 0.70))


@dataclass(frozen=True)
class Angles:
    """Stance angles (rad): shank at heel strike and toe off, foot pitch at heel strike and toe off."""

    theta_hs: float
    theta_to: float
    beta_hs: float
    beta_to: float
    theta_stand: float = math.radians(3.0)

    @classmethod
    def for_speed(cls, speed: float, scale: float = 1.0) -> "Angles":
        """Angles growing with speed (Winter 2009 segment angles at 1.2-1.4 m/s as the anchor); ``scale``
        shrinks the excursions (short steps: shuffling, turning)."""
        k = speed / 1.2
        return cls(theta_hs=-math.radians(10.0 + 8.0 * k) * scale, theta_to=math.radians(30.0 + 15.0 * k) * scale,
                   beta_hs=math.radians(8.0 + 12.0 * k) * scale, beta_to=math.radians(25.0 + 25.0 * k) * scale)


@dataclass(frozen=True)
class Gait:
    """Steady gait of one walker: speed (m/s), step length (m), stance share per side, step width (m)."""

    speed: float
    step_length: float
    stance_left: float
    stance_right: float
    step_width: float = 0.13
    shape: str = "sharp"
    variability: float = 0.02
    step_time_ratio_left: float = 1.0
    step_length_ratio_left: float = 1.0
    angle_scale: float = 1.0
    swing_lift: float = 0.06
    swing_arc: float = 0.015

    @classmethod
    def for_speed(cls, speed: float, **kw: object) -> "Gait":
        """Cadence, step length and stance share from the published relations at ``speed``."""
        beta = stance_fraction_for_speed(speed)
        base: dict[str, object] = dict(speed=speed, step_length=step_length_for_speed(speed), stance_left=beta,
                                       stance_right=beta)
        base.update(kw)
        return cls(**base)  # type: ignore[arg-type]

    @property
    def step_time(self) -> float:
        """Time of one step (s): step length over speed."""
        return self.step_length / self.speed

    def problem(self) -> str | None:
        """The reason this gait cannot be walked, or None."""
        checks = [
            (0.2 <= self.speed <= 2.2, f"speed must be in [0.2, 2.2] m/s, got {self.speed}"),
            (0.15 <= self.step_length <= 1.2, f"step_length must be in [0.15, 1.2] m, got {self.step_length}"),
            (all(0.52 <= b <= 0.8 for b in (self.stance_left, self.stance_right)),
             "stance shares must be in [0.52, 0.8]"),
            (0.11 <= self.step_width <= 0.4, f"step_width must be in [0.11, 0.4] m (shins 0.055 m), "
                                             f"got {self.step_width}"),
            (self.shape in SHAPES, f"shape must be one of {sorted(SHAPES)}, got {self.shape!r}"),
            (0.0 <= self.variability <= 0.1, f"variability (CV) must be in [0, 0.1], got {self.variability}"),
        ]
        return next((msg for ok, msg in checks if not ok), None)


# ------------------------------------------------------------------ segments
_CHANNELS = 5   # base x, base y, ankle height z, shank angle theta, heading psi


def _smoothstep(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _bump(s: np.ndarray) -> np.ndarray:
    """64 s^3 (1-s)^3: 1 at s = 1/2, zero with zero rate and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return 64.0 * (s * (1.0 - s)) ** 3


def _rate_profile(shape: str, start: str, end: str) -> Callable[[np.ndarray], np.ndarray]:
    """Normalised cumulative shank rotation G(tau), G(0) = 0, G(1) = 1, for a stance from heel strike
    ('hs') or standing ('stand') to toe off ('to') or standing."""
    pts = list(SHAPES[shape])
    if start == "stand":   # push-off from standing: the foot is flat, the shank at rest; the profile's terminal half
        tail = [(tau, r) for tau, r in pts if tau >= HEEL_RISE]
        pts = [(0.0, 0.0)] + [(0.3 + (tau - HEEL_RISE) / (1.0 - HEEL_RISE) * 0.7, r) for tau, r in tail]
    if end == "stand":     # coming to rest on this foot: the loading response, then the shank slows to rest
        head = [(tau, r) for tau, r in pts if tau <= FOOT_FLAT + 1e-9]
        pts = [(tau / FOOT_FLAT * 0.35, r) for tau, r in head] + [(1.0, 0.0)]
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    anti = PchipInterpolator(x, y).antiderivative()
    total = float(anti(1.0))
    return lambda tau: anti(np.clip(tau, 0.0, 1.0)) / total


@dataclass
class _Segment:
    """One piece of a leg's timeline on [t0, t1]."""

    kind: str                  # 'stance', 'stand', 'pivot', 'swing'
    t0: float
    t1: float
    heel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    psi: float = 0.0
    side: str = "left"
    start: str = "hs"          # stance: 'hs' | 'stand'
    end: str = "to"            # stance: 'to' | 'stand'
    angles: Angles | None = None
    shape: str = "sharp"
    sway: Callable[[np.ndarray], np.ndarray] | None = None   # stand: (n,) times -> (n, 2) AP, ML shank tilt (rad)
    centre: np.ndarray = field(default_factory=lambda: np.zeros(2))  # pivot: rotation centre of the shins
    turn: float = 0.0          # pivot: rotation (rad)
    h: float = SHIN_HEIGHT
    lift: float = 0.06
    arc: float = 0.015

    def channels(self, t: np.ndarray) -> np.ndarray:
        """(n, 5) base x, base y, z, theta, psi at times ``t`` (not for swings)."""
        t = np.asarray(t, dtype=float)
        e = np.array([math.cos(self.psi), math.sin(self.psi)])
        n = np.array([-e[1], e[0]])
        out = np.empty((t.size, _CHANNELS))
        out[:, 4] = self.psi
        if self.kind == "stance":
            ang = self.angles or Angles.for_speed(1.2)
            tau = (t - self.t0) / (self.t1 - self.t0)
            beta = np.zeros_like(tau)
            if self.start == "hs":
                beta = np.where(tau < FOOT_FLAT, ang.beta_hs * (1.0 - tau / FOOT_FLAT) ** 2, 0.0)
            if self.end == "to":
                rise = 0.25 if self.start == "stand" else HEEL_RISE
                s = np.clip((tau - rise) / (1.0 - rise), 0.0, 1.0)
                beta = beta - ang.beta_to * s * s
            # heel rocker (beta > 0) about the heel centre, forefoot rocker (beta < 0) about the metatarsal heads
            pivot = np.where(beta < 0.0, MTP_AHEAD, 0.0)
            ax, az = ANKLE_AHEAD - pivot, ANKLE_HEIGHT
            u = pivot + ax * np.cos(beta) - az * np.sin(beta)
            z = ax * np.sin(beta) + az * np.cos(beta)
            th0 = ang.theta_hs if self.start == "hs" else ang.theta_stand
            th1 = ang.theta_to if self.end == "to" else ang.theta_stand
            theta = th0 + (th1 - th0) * _rate_profile(self.shape, self.start, self.end)(tau)
            outward = 1.0 if self.side == "left" else -1.0
            lateral = outward * SWAY_FRONTAL * np.sin(np.pi * np.clip(tau, 0.0, 1.0))
            base = self.heel + u[:, None] * e + lateral[:, None] * n
            out[:, 0:2], out[:, 2], out[:, 3] = base, z, theta
            return out
        ang = self.angles or Angles.for_speed(1.2)
        foot = self.heel + ANKLE_AHEAD * e
        if self.kind == "stand":
            tilt = np.zeros((t.size, 2)) if self.sway is None else self.sway(t)
            ramp = min(0.3, (self.t1 - self.t0) / 3.0)
            window = _smoothstep((t - self.t0) / ramp) * _smoothstep((self.t1 - t) / ramp) if ramp > 0 else 0 * t
            lever = self.h - ANKLE_HEIGHT
            out[:, 0:2] = foot + (lever * np.tan(tilt[:, 1] * window))[:, None] * n
            out[:, 2] = ANKLE_HEIGHT
            out[:, 3] = ang.theta_stand + tilt[:, 0] * window
            return out
        if self.kind == "pivot":
            phi = self.turn * _smoothstep((t - self.t0) / (self.t1 - self.t0))
            off = (self.h - ANKLE_HEIGHT) * math.tan(ang.theta_stand)
            shin0 = foot + off * e
            c, s = np.cos(phi), np.sin(phi)
            rel = shin0 - self.centre
            shin = self.centre + np.column_stack((c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]))
            psi = self.psi + phi
            out[:, 0:2] = shin - off * np.column_stack((np.cos(psi), np.sin(psi)))
            out[:, 2], out[:, 3], out[:, 4] = ANKLE_HEIGHT, ang.theta_stand, psi
            return out
        raise ValueError(f"segment kind {self.kind!r} has no closed form")

    def state(self, at_end: bool) -> np.ndarray:
        """(3, 5) value, rate, acceleration of the channels at t1 (``at_end``) or t0, one-sided."""
        d = 1e-4
        if at_end:
            ts = self.t1 - d * np.arange(4)
            f = self.channels(ts)
            v1 = (3 * f[0] - 4 * f[1] + f[2]) / (2 * d)
            a1 = (2 * f[0] - 5 * f[1] + 4 * f[2] - f[3]) / (d * d)
        else:
            ts = self.t0 + d * np.arange(4)
            f = self.channels(ts)
            v1 = (-3 * f[0] + 4 * f[1] - f[2]) / (2 * d)
            a1 = (2 * f[0] - 5 * f[1] + 4 * f[2] - f[3]) / (d * d)
        return np.vstack((f[0], v1, a1))


def _quintic(t: np.ndarray, t0: float, t1: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quintic Hermite from state ``a`` (3, k: value, rate, acc) at t0 to ``b`` at t1, at times t -> (n, k)."""
    h = t1 - t0
    s = np.clip((np.asarray(t, dtype=float) - t0) / h, 0.0, 1.0)[:, None]
    s2, s3 = s * s, s * s * s
    h00 = 1 - 10 * s3 + 15 * s3 * s - 6 * s3 * s2
    h10 = s - 6 * s3 + 8 * s3 * s - 3 * s3 * s2
    h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s3 * s - 0.5 * s3 * s2
    h01 = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
    h11 = -4 * s3 + 7 * s3 * s - 3 * s3 * s2
    h21 = 0.5 * s3 - s3 * s + 0.5 * s3 * s2
    return h00 * a[0] + h10 * h * a[1] + h20 * h * h * a[2] + h01 * b[0] + h11 * h * b[1] + h21 * h * h * b[2]


def _swing_travel(t: np.ndarray, t0: float, t1: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The ankle's floor travel in swing, (n, k): velocity v0 + (v1 - v0) s + c 4 s (1 - s) over
    s = (t - t0) / T, from the toe-off to the heel-strike velocity, c making the travel p1 - p0.  The
    parabolic bump peaks at 1.5 x its mean (a minimum-jerk profile at 1.875 x), as the swing foot's
    forward speed, broad around mid-swing (gait-background.md §5.2)."""
    big_t = t1 - t0
    s = np.clip((np.asarray(t, dtype=float) - t0) / big_t, 0.0, 1.0)[:, None]
    v0, v1 = a[1], b[1]
    c = 1.5 * ((b[0] - a[0]) / big_t - (v0 + v1) / 2.0)
    return a[0] + big_t * (v0 * s + (v1 - v0) * s * s / 2.0 + c * (2.0 * s * s - 4.0 / 3.0 * s ** 3))


# ------------------------------------------------------------------ truth
@dataclass(frozen=True)
class Footfall:
    """One stance's walkway truth: FC and FO times (s; NaN = not in the recording), the footprint
    (heel centre at FC), the shin centre at FC, the shin's minimum-speed instant in the stance,
    its walking bout (-1: none) and turn flag."""

    side: str
    fc_t: float
    fo_t: float
    foot_x: float
    foot_y: float
    shin_x: float
    shin_y: float
    heading: float
    bout: int
    turn: int
    min_speed_t: float = math.nan


@dataclass(frozen=True)
class Span:
    """A labelled stretch of time: 'walk' (a bout), 'turn' or 'stand'."""

    t_begin: float
    t_end: float
    label: str
    bout: int = -1


@dataclass(frozen=True)
class FamilySpec:
    """What a family walker was built from (also the interface fields the scene and tests read)."""

    name: str
    speed: float
    step_length: float
    stance_fraction: float
    step_width: float
    shape: str
    variability: float
    seed: int
    leg_radius: float = 0.055
    standing_before: float = 1.5
    shin_height: float = SHIN_HEIGHT
    options: dict = field(default_factory=dict)


class FamilyWalker:
    """Two shins driven by feet and shanks along a choreography; same interface as ``walker.Walker``."""

    def __init__(self, spec: FamilySpec, t0: float, legs: dict[str, list[_Segment]], footfalls: list[Footfall],
                 spans: list[Span]) -> None:
        self.spec = spec
        self.t0 = float(t0)
        self._segments = legs
        self._spans = spans
        self._t_end = max(seg.t1 for segs in legs.values() for seg in segs)
        grid = np.arange(self.t0, self._t_end + GRID_DT / 2, GRID_DT)
        self._grid = grid
        self._track: dict[str, CubicSpline] = {}
        self._psi: dict[str, np.ndarray] = {}
        for side in SIDES:
            ch = self._channels(side, grid)
            e = np.column_stack((np.cos(ch[:, 4]), np.sin(ch[:, 4])))
            shin = ch[:, 0:2] + ((spec.shin_height - ch[:, 2]) * np.tan(ch[:, 3]))[:, None] * e
            self._track[side] = CubicSpline(grid, shin, axis=0, bc_type="clamped")
            self._psi[side] = ch[:, 4]
        self._footfalls = [self._complete(f) for f in footfalls]

    # ----------------------------------------------------------- interface
    @property
    def t_end(self) -> float:
        """Scenario time (s) at which the walk ends."""
        return self._t_end

    @property
    def duration(self) -> float:
        """Length of the walk (s), from t0 to t_end."""
        return self._t_end - self.t0

    def positions(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """World shin-centre positions {'left': (n, 2), 'right': (n, 2)} at times ``t``."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t0, self._t_end)
        return {side: self._track[side](t) for side in SIDES}

    def velocities(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """World shin-centre velocities {'left': (n, 2), 'right': (n, 2)} at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = ((t >= self.t0) & (t <= self._t_end))[:, None]
        tc = np.clip(t, self.t0, self._t_end)
        return {side: np.where(inside, self._track[side](tc, 1), 0.0) for side in SIDES}

    def headings(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Each leg's sagittal heading (rad) at times ``t`` (the shank's plane; for non-circular outlines)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t0, self._t_end)
        return {side: np.interp(t, self._grid, self._psi[side]) for side in SIDES}

    def footfalls(self) -> list[Footfall]:
        """Every stance of the recording, in FC order (a stance in progress at the start has fc_t NaN)."""
        return list(self._footfalls)

    def spans(self) -> list[Span]:
        """Walking bouts, turns and standing, in time order, covering [t0, t_end]."""
        return list(self._spans)

    def contacts(self) -> list[Contact]:
        """Initial contacts (FC) of every stance, with the shin centre at FC, in time order."""
        return [Contact(f.side, f.fc_t, f.shin_x, f.shin_y) for f in self._footfalls if math.isfinite(f.fc_t)]

    def stances(self) -> list[Stance]:
        """Stances as ``walker.Stance`` (t_on = FC or t0, t_off = FO or t_end)."""
        out = []
        for f in self._footfalls:
            t_on = f.fc_t if math.isfinite(f.fc_t) else self.t0
            t_off = f.fo_t if math.isfinite(f.fo_t) else self._t_end
            out.append(Stance(f.side, t_on, t_off, Contact(f.side, t_on, f.shin_x, f.shin_y)))
        return out

    def steps(self) -> list[StepTruth]:
        """Walkway step parameters (heel to heel, GAITRite definitions) of the walking bouts' footfalls,
        each bout on its own; turn steps are not walking steps."""
        out: list[StepTruth] = []
        for b in sorted({f.bout for f in self._footfalls if f.bout >= 0}):
            prints = [Contact(f.side, f.fc_t, f.foot_x, f.foot_y) for f in self._footfalls
                      if f.bout == b and not f.turn and math.isfinite(f.fc_t)]
            out += steps_from_contacts(prints)
        return out

    def bout_distances(self) -> list[float]:
        """Per walking bout, the distance between the heel midpoints standing before and after it."""
        out = []
        for span in (s for s in self._spans if s.label == "walk"):
            mids = [self._heel_mid(t) for t in (span.t_begin, span.t_end)]
            out.append(float(np.linalg.norm(mids[1] - mids[0])))
        return out

    def distance(self) -> float:
        """Walking distance: the sum over bouts of the distance between the standing positions."""
        return float(sum(self.bout_distances()))

    def spec_dict(self) -> dict:
        """The walk's specification as a plain dict (for the truth file)."""
        return asdict(self.spec)

    # ------------------------------------------------------------ private
    def _heel_mid(self, t: float) -> np.ndarray:
        heels = []
        for side in SIDES:
            seg = next((s for s in self._segments[side] if s.t0 - 1e-9 <= t <= s.t1 + 1e-9 and s.kind != "swing"),
                       None)
            if seg is None:
                seg = min((s for s in self._segments[side] if s.kind != "swing"),
                          key=lambda s: min(abs(s.t0 - t), abs(s.t1 - t)))
            heels.append(seg.heel)
        return (heels[0] + heels[1]) / 2.0

    def _channels(self, side: str, t: np.ndarray) -> np.ndarray:
        segs = self._segments[side]
        out = np.empty((t.size, _CHANNELS))
        starts = np.array([s.t0 for s in segs])
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1)
        for k, seg in enumerate(segs):
            sel = idx == k
            if not np.any(sel):
                continue
            if seg.kind != "swing":
                out[sel] = seg.channels(t[sel])
                continue
            a, b = segs[k - 1].state(True), segs[k + 1].state(False)
            a[2], b[2] = 0.0, 0.0     # C1 joins: the stance's end acceleration would make the short swing overshoot
            b[0, 4] = a[0, 4] + (b[0, 4] - a[0, 4] + math.pi) % (2 * math.pi) - math.pi
            ts = t[sel]
            ch = _quintic(ts, seg.t0, seg.t1, a, b)
            ch[:, 0:2] = _swing_travel(ts, seg.t0, seg.t1, a[:, 0:2], b[:, 0:2])
            s = (ts - seg.t0) / (seg.t1 - seg.t0)
            travel = b[0, 0:2] - a[0, 0:2]
            mean_psi = (a[0, 4] + b[0, 4]) / 2.0
            normal = np.array([-math.sin(mean_psi), math.cos(mean_psi)])
            outward = 1.0 if seg.side == "left" else -1.0
            short = min(1.0, float(np.linalg.norm(travel)) / 0.3)     # short steps clear the floor less
            ch[:, 0:2] += (outward * seg.arc * short * _bump(s))[:, None] * normal
            ch[:, 2] += seg.lift * short * _bump(s)
            out[sel] = ch
        return out

    def _complete(self, f: Footfall) -> Footfall:
        """Shin centre at FC and the minimum-speed instant of the stance, from the track."""
        if not math.isfinite(f.fc_t):
            return f
        shin = self._track[f.side](f.fc_t)
        t_off = f.fo_t if math.isfinite(f.fo_t) else min(self._t_end, f.fc_t + 1.5)
        grid = np.arange(f.fc_t, t_off, 1e-3)
        t_min = math.nan
        if grid.size >= 3:
            speed = np.linalg.norm(self._track[f.side](grid, 1), axis=1)
            t_min = float(grid[int(np.argmin(speed))])
        return replace(f, shin_x=float(shin[0]), shin_y=float(shin[1]), min_speed_t=t_min)


# ------------------------------------------------------------ choreography
@dataclass(frozen=True)
class Route:
    """Where a walk happens: start of the walkway, its heading (rad) and length (m)."""

    start: tuple[float, float]
    heading: float
    length: float


def _sway_function(rng: np.random.Generator, ap_rms_deg: float = 0.4,
                   ml_rms_deg: float = 0.25) -> Callable[[np.ndarray], np.ndarray]:
    """Quiet-standing sway of the body about the ankles: a few sinusoids in 0.1-0.6 Hz with the given RMS
    shank tilts (AP, ML), the same for both legs (Winter 1995)."""
    freqs = rng.uniform(0.1, 0.6, size=(2, 4))
    phases = rng.uniform(0, 2 * np.pi, size=(2, 4))
    amps = rng.uniform(0.5, 1.0, size=(2, 4))
    rms = np.radians([ap_rms_deg, ml_rms_deg])
    amps *= (rms / np.sqrt(0.5 * np.sum(amps**2, axis=1)))[:, None]

    def sway(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)[:, None]
        return np.column_stack([np.sum(amps[i] * np.sin(2 * np.pi * freqs[i] * t + phases[i]), axis=1)
                                for i in range(2)])
    return sway


class Choreographer:
    """Builds a FamilyWalker action by action: stand, walk, stepping turn, pivot."""

    def __init__(self, route: Route, gait: Gait, t0: float, seed: int, h: float = SHIN_HEIGHT) -> None:
        problem = gait.problem()
        if problem:
            raise ValueError(f"walker rejected: {problem}")
        self.gait = gait
        self.t0 = float(t0)
        self.h = h
        self.rng = np.random.default_rng(seed)
        self.sway = _sway_function(self.rng)
        e = np.array([math.cos(route.heading), math.sin(route.heading)])
        n = np.array([-e[1], e[0]])
        centre = np.asarray(route.start, dtype=float)
        self.route = route
        self.psi = route.heading
        self.feet = {"left": centre + gait.step_width / 2 * n, "right": centre - gait.step_width / 2 * n}
        self.free = dict.fromkeys(SIDES, self.t0)       # each leg's time of rest (standing from then on)
        self.legs: dict[str, list[_Segment]] = {s: [] for s in SIDES}
        self.footfalls: list[Footfall] = []
        self.open: dict[str, Footfall | None] = {
            s: Footfall(s, math.nan, math.nan, float(self.feet[s][0]), float(self.feet[s][1]), 0.0, 0.0, self.psi,
                        -1, 0) for s in SIDES}
        self.spans: list[Span] = []
        self.bouts = 0
        self.next_lead = "right"

    # ------------------------------------------------------------ actions
    @property
    def now(self) -> float:
        """Time (s) at which both feet are free for the next movement."""
        return max(self.free.values())

    def stand(self, duration: float) -> "Choreographer":
        """Both feet stand still for ``duration`` s; returns self."""
        t = self.now
        self._label(t, t + duration, "stand")
        for side in SIDES:
            self._stand_until(side, t + duration)
        return self

    def walk(self, distance: float, gait: Gait | None = None) -> "Choreographer":
        """A bout from standing along the current heading: initiation, steady steps, termination
        (the trailing foot closes beside the leading one)."""
        g = gait or self.gait
        e = np.array([math.cos(self.psi), math.sin(self.psi)])
        n = np.array([-e[1], e[0]])
        centre = (self.feet["left"] + self.feet["right"]) / 2.0
        cv = g.variability
        lead = self.next_lead
        other = "left" if lead == "right" else "right"
        n_reg = max(2, int(round((distance - (INITIATION_STEP + TERMINATION_STEP) * g.step_length)
                                 / g.step_length)) + 2)
        sides = [lead if k % 2 == 0 else other for k in range(n_reg + 1)]
        ratio = {"left": g.step_length_ratio_left, "right": 2.0 - g.step_length_ratio_left}
        u, places = 0.0, []
        for k, side in enumerate(sides):
            if k == 0:
                step = INITIATION_STEP * g.step_length
            elif k == n_reg - 1:
                step = TERMINATION_STEP * g.step_length
            elif k == n_reg:
                step = 0.0                           # closing: beside the other foot
            else:
                step = g.step_length * ratio[side] * (1.0 + cv * self.rng.standard_normal())
            u += step if k < n_reg else 0.0
            width = g.step_width / 2.0 * (1.0 + cv * self.rng.standard_normal())
            sign = 1.0 if side == "left" else -1.0
            scale = float(np.clip(step / g.step_length, 0.4, 1.0)) if k > 0 else INITIATION_STEP
            places.append((side, centre + u * e + sign * width * n, self.psi, scale))
        self.bouts += 1
        self._steps(places, g, bout=self.bouts - 1, label="walk")
        self.next_lead = other if n_reg % 2 == 0 else lead
        return self

    def stepping_turn(self, angle: float = math.pi, n_steps: int = 4, step_time: float = 0.55) -> "Choreographer":
        """Turn on the spot by small steps: each footfall turns the feet by angle/n_steps about the body
        centre (the first step with the foot on the inside of the turn)."""
        g = self.gait
        centre = (self.feet["left"] + self.feet["right"]) / 2.0
        first = "left" if angle > 0 else "right"
        other = "right" if first == "left" else "left"
        places = []
        for k in range(n_steps + 1):
            psi = self.psi + angle * min(k + 1, n_steps) / n_steps
            side = first if k % 2 == 0 else other
            n = np.array([-math.sin(psi), math.cos(psi)])
            sign = 1.0 if side == "left" else -1.0
            places.append((side, centre + sign * g.step_width / 2.0 * n, psi, 0.4))
        turn_gait = replace(g, speed=0.5, step_length=0.3 * step_time / 0.55, stance_left=0.66, stance_right=0.66,
                            variability=0.0)
        turn_gait = replace(turn_gait, speed=turn_gait.step_length / step_time)
        self._steps(places, turn_gait, bout=-1, label="turn")
        self.psi = places[-1][2]
        self.next_lead = "right" if places[-1][0] == "left" else "left"
        return self

    def pivot(self, angle: float = math.pi, duration: float = 1.6) -> "Choreographer":
        """Turn in place on both feet: the shins rotate about their midpoint (and swap sides for 180°)."""
        t = self.now
        for side in SIDES:
            self._stand_until(side, t)
        ang = Angles.for_speed(self.gait.speed)
        e = np.array([math.cos(self.psi), math.sin(self.psi)])
        off = (self.h - ANKLE_HEIGHT) * math.tan(ang.theta_stand)
        shins = {s: self.feet[s] + ANKLE_AHEAD * e + off * e for s in SIDES}
        centre = (shins["left"] + shins["right"]) / 2.0
        c, s_ = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s_], [s_, c]])
        for side in SIDES:
            self.legs[side].append(_Segment("pivot", t, t + duration, heel=self.feet[side].copy(), psi=self.psi,
                                            side=side, angles=ang, centre=centre, turn=angle, h=self.h))
            new_shin = centre + rot @ (shins[side] - centre)
            psi = self.psi + angle
            e2 = np.array([math.cos(psi), math.sin(psi)])
            self.feet[side] = new_shin - off * e2 - ANKLE_AHEAD * e2
            self.free[side] = t + duration
        self._label(t, t + duration, "turn")
        self.psi += angle
        return self

    def build(self, spec: FamilySpec) -> FamilyWalker:
        """The walker of the movements so far (both feet standing until the end)."""
        t_end = self.now
        for side in SIDES:
            self._stand_until(side, t_end)
            f = self.open[side]
            if f is not None:
                self.footfalls.append(f)
                self.open[side] = None
        falls = sorted(self.footfalls, key=lambda f: (f.fc_t if math.isfinite(f.fc_t) else -math.inf, f.side))
        return FamilyWalker(spec, self.t0, self.legs, falls, self._merged_spans(t_end))

    # ------------------------------------------------------------ private
    def _label(self, t0: float, t1: float, label: str, bout: int = -1) -> None:
        if t1 > t0:
            self.spans.append(Span(t0, t1, label, bout))

    def _merged_spans(self, t_end: float) -> list[Span]:
        spans = sorted(self.spans, key=lambda s: s.t_begin)
        out: list[Span] = []
        t = self.t0
        for s in spans:
            if s.t_begin > t + 1e-9:
                out.append(Span(t, s.t_begin, "stand"))
            out.append(Span(max(s.t_begin, t), s.t_end, s.label, s.bout))
            t = max(t, s.t_end)
        if t_end > t + 1e-9:
            out.append(Span(t, t_end, "stand"))
        merged: list[Span] = []
        for s in out:
            if merged and merged[-1].label == s.label == "stand":
                merged[-1] = Span(merged[-1].t_begin, s.t_end, "stand")
            else:
                merged.append(s)
        return merged

    def _stand_until(self, side: str, t: float) -> None:
        if t > self.free[side] + 1e-9:
            self.legs[side].append(_Segment("stand", self.free[side], t, heel=self.feet[side].copy(), psi=self.psi,
                                            side=side, angles=Angles.for_speed(self.gait.speed),
                                            sway=self.sway, h=self.h))
            self.free[side] = t

    def _steps(self, places: Sequence[tuple[str, np.ndarray, float, float]], g: Gait, bout: int, label: str) -> None:
        """Footfalls at ``places`` (side, heel, heading, angle scale of the step) from standing, ending
        standing on the last two."""
        cv = g.variability
        rng = self.rng
        stance = {"left": g.stance_left, "right": g.stance_right}
        t_step = {"left": g.step_time * g.step_time_ratio_left, "right": g.step_time * (2.0 - g.step_time_ratio_left)}
        mean_t = g.step_time
        lead, trail = places[0][0], places[1][0]
        t_go = self.now
        for side in SIDES:
            self._stand_until(side, t_go)
        n = len(places)
        fc = np.empty(n)
        push = {s: 1.5 * stance[s] * mean_t for s in SIDES}     # heel rise to toe off of a stance, 2/3 of it
        fc[0] = t_go + push[lead] + 2.0 * mean_t * (1.0 - stance[lead])
        for k in range(1, n):
            fc[k] = fc[k - 1] + t_step[places[k][0]] * (1.0 + cv * rng.standard_normal())
        # foot off of stance k: double support after the next contact (2 beta - 1) T, kept inside its bounds
        fo = np.full(n, np.nan)
        for k in range(n - 2):
            ds = (2.0 * stance[places[k][0]] - 1.0) * mean_t * (1.0 + cv * rng.standard_normal())
            lo, hi = fc[k + 1] + 0.3 * (2 * stance[places[k][0]] - 1) * mean_t, fc[k + 2] - 0.45 * (fc[k + 2] - fc[k + 1])
            fo[k] = float(np.clip(fc[k + 1] + ds, lo, hi))
        # both feet push off from standing: the leading one before fc[0], the trailing one after it. The body
        # has barely moved when the leading foot leaves, so its shank tilts at toe off as its short first
        # step's landing does (a steady toe-off tilt would carry the shin most of the step before the swing,
        # which would then hover over the floor for a quarter second)
        for side, t_off, scale in ((lead, t_go + push[lead], places[0][3]),
                                   (trail, fc[0] + (2.0 * stance[trail] - 1.0) * mean_t, 1.0)):
            ang = Angles.for_speed(g.speed, g.angle_scale * scale)
            t_push = t_off - push[side]
            self._stand_until(side, t_push)
            self.legs[side].append(_Segment("stance", t_push, t_off, heel=self.feet[side].copy(), psi=self.psi,
                                            side=side, start="stand", end="to", angles=ang, shape=g.shape, h=self.h))
            f = self.open[side]
            if f is not None:
                self.footfalls.append(replace(f, fo_t=t_off))
            self.open[side] = None
            self.free[side] = t_off
        for k, (side, heel, psi, scale) in enumerate(places):
            ang = Angles.for_speed(g.speed, g.angle_scale * scale)
            self.legs[side].append(_Segment("swing", self.free[side], fc[k], side=side, lift=g.swing_lift,
                                            arc=g.swing_arc, h=self.h))
            last = k >= n - 2
            t_off = fc[k] + 0.5 * stance[side] * 2 * mean_t if last else fo[k]
            self.legs[side].append(_Segment("stance", fc[k], t_off, heel=np.asarray(heel, float).copy(), psi=psi,
                                            side=side, start="hs", end="stand" if last else "to", angles=ang,
                                            shape=g.shape, h=self.h))
            fall = Footfall(side, float(fc[k]), math.nan if last else float(t_off), float(heel[0]), float(heel[1]),
                            0.0, 0.0, psi, bout, int(label == "turn"))
            if last:
                self.open[side] = fall
            else:
                self.footfalls.append(fall)
            self.feet[side] = np.asarray(heel, float).copy()
            self.free[side] = float(t_off)
        self._label(t_go, max(self.free.values()), label, bout)


# ------------------------------------------------------------------ members
SPEEDS_MPS: dict[str, float] = {"slow": 0.6, "normal": 1.2, "fast": 1.7}
"""The family's named speeds (m/s); members scale them (the shuffle walks at 0.45 x)."""


def _gait(speed: float, **kw: object) -> Gait:
    return Gait.for_speed(speed, **kw)


def _straight(ch: Choreographer, route: Route, opts: dict) -> None:
    ch.stand(opts.get("stand", 1.5)).walk(route.length).stand(opts.get("stand", 1.5))


def _out_and_back(turn: str) -> Callable[[Choreographer, Route, dict], None]:
    def build(ch: Choreographer, route: Route, opts: dict) -> None:
        ch.stand(opts.get("stand", 1.5)).walk(route.length).stand(1.0)
        if turn == "pivot":
            ch.pivot(math.pi)
        else:
            ch.stepping_turn(math.pi)
        ch.stand(1.0).walk(route.length).stand(opts.get("stand", 1.5))
    return build


def _stop_mid(ch: Choreographer, route: Route, opts: dict) -> None:
    ch.stand(1.5).walk(route.length / 2.0).stand(opts.get("pause", 2.0)).walk(route.length / 2.0).stand(1.5)


def _passes(ch: Choreographer, route: Route, opts: dict) -> None:
    n = int(opts.get("passes", 6))
    ch.stand(1.5)
    for k in range(n):
        ch.walk(route.length).stand(1.5)
        if k < n - 1:
            (ch.pivot(math.pi) if k % 2 == 0 else ch.stepping_turn(math.pi)).stand(1.0)


def _standing(ch: Choreographer, route: Route, opts: dict) -> None:
    ch.stand(float(opts.get("duration", 10.0)))


@dataclass(frozen=True)
class Member:
    """A family member: how its gait derives from the speed, and its choreography."""

    description: str
    gait: Callable[[float, np.random.Generator], Gait]
    script: Callable[[Choreographer, Route, dict], None]


def _drawn(v: float, rng: np.random.Generator, **kw: object) -> Gait:
    """Gait at ``v`` with the shank profile drawn at random (for members that are not about the shape)."""
    shape = str(kw.pop("shape", rng.choice(sorted(SHAPES))))
    return _gait(v, shape=shape, **kw)


MEMBERS: dict[str, Member] = {
    "sharp": Member("straight pass, shank rate with a sharp minimum at 1/3 of stance",
                    lambda v, r: _gait(v, shape="sharp"), _straight),
    "plateau": Member("straight pass, slow even shank rotation through mid-stance",
                      lambda v, r: _gait(v, shape="plateau"), _straight),
    "double": Member("straight pass, two minima (end of loading response, heel rise)",
                     lambda v, r: _gait(v, shape="double"), _straight),
    "shuffle": Member("slow shuffle: 0.45 x speed, small shank and foot excursions, low short swing",
                      lambda v, r: _gait(max(0.35, 0.45 * v), shape="plateau", angle_scale=0.6, swing_lift=0.025,
                                         stance_left=0.70, stance_right=0.70), _straight),
    "asymmetric": Member("hemiparetic pattern: right stance 6 points shorter, right step 15 % shorter, "
                         "right step time 8 % longer", lambda v, r: replace(
                             _drawn(v, r), stance_left=stance_fraction_for_speed(v) + 0.03,
                             stance_right=stance_fraction_for_speed(v) - 0.03, step_length_ratio_left=1.075,
                             step_time_ratio_left=0.96), _straight),
    "variable": Member("step length and time CV 8 %", lambda v, r: _drawn(v, r, variability=0.08), _straight),
    "stop_mid": Member("stops half way for 2 s, then walks on", lambda v, r: _drawn(v, r), _stop_mid),
    "pivot_turn": Member("pass, 180° pivot on both feet (shins swap sides), pass back",
                         lambda v, r: _drawn(v, r), _out_and_back("pivot")),
    "stepping_turn": Member("pass, 180° turn in four small steps, pass back",
                            lambda v, r: _drawn(v, r), _out_and_back("steps")),
    "passes": Member("several passes (default 6) with standing and 180° turns between (pivot and stepping "
                     "alternately)", lambda v, r: _drawn(v, r), _passes),
    "standing": Member("stands still with postural sway (no contact at all)",
                       lambda v, r: _gait(v), _standing),
}


def family_walker(name: str, route: Route, speed: float | str = "normal", seed: int = 0, t0: float = 0.0,
                  **options: object) -> FamilyWalker:
    """Family member ``name`` walking ``route`` at ``speed`` (m/s or a name of ``SPEEDS_MPS``); ``seed``
    draws its variability, sway and free choices; ``options`` reach its script (passes, stand, pause,
    duration)."""
    if name not in MEMBERS:
        raise ValueError(f"unknown walker {name!r}; choose one of {sorted(MEMBERS)}")
    if isinstance(speed, str):
        if speed not in SPEEDS_MPS:
            raise ValueError(f"unknown speed {speed!r}; choose one of {tuple(SPEEDS_MPS)} or give m/s")
        v = SPEEDS_MPS[speed]
    else:
        v = float(speed)
    if not 0.3 <= v <= 2.0:
        raise ValueError(f"walking speed must be in [0.3, 2.0] m/s, got {v}")
    member = MEMBERS[name]
    rng = np.random.default_rng([seed, 7])
    gait = member.gait(v, rng)
    ch = Choreographer(route, gait, t0, seed)
    member.script(ch, route, dict(options))
    spec = FamilySpec(name=name, speed=gait.speed, step_length=gait.step_length,
                      stance_fraction=(gait.stance_left + gait.stance_right) / 2, step_width=gait.step_width,
                      shape=gait.shape, variability=gait.variability, seed=seed,
                      standing_before=1.5, options={k: v for k, v in options.items()})
    return ch.build(spec)
