"""A walking person's two shins at scan height (0.3 m), with exact ground truth.

Gait model (gait-background.md §5): legs in antiphase, stance ``stance_fraction``
of the cycle, gait initiation from standing and a closing step at the end.  At
0.3 m the shin is not still in stance: the shank pivots over the ankle, so the
shin creeps forward by ``stance_creep`` and swings at ``swing_peak_ratio`` times
the walking speed.

Each leg's forward coordinate is a quintic Hermite spline through knots
(time, position, velocity, acceleration): heel strike (HS), mid-stance (MS),
toe-off (TO), mid-swing (MSW) and rest knots.  The MS and MSW knots carry zero
acceleration and the velocity that makes each half-interval exactly the
integral of a cubic velocity Hermite, so velocity is C1 and each half is
monotone.  The foot contact is the instant of minimum shin speed within the
stance (found numerically), or the instant the shin comes to rest at the end.  Lateral motion: ``±step_width/2`` plus a small outward
swing arc, on the same knots.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

SIDES = ("left", "right")


@dataclass(frozen=True)
class WalkSpec:
    """A straight walk.  Lengths in m, times in s, angles in rad (world frame)."""

    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    speed: float = 1.2
    step_length: float = 0.65
    step_width: float = 0.15
    n_strides: int | None = 3
    distance: float | None = None
    stance_fraction: float = 0.6
    leg_radius: float = 0.055
    standing_before: float = 1.0
    standing_after: float = 1.0
    first_side: str = "right"
    seed: int = 0
    variability: float = 0.02
    stance_creep: float = 0.30
    swing_peak_ratio: float = 2.75
    swing_arc: float = 0.015

    def __post_init__(self) -> None:
        reason = self.problem()
        if reason:
            raise ValueError(f"WalkSpec rejected: {reason}")

    def problem(self) -> str | None:
        """The reason this spec is not walkable, or None."""
        checks = [
            (self.speed > 0.05, f"speed must be > 0.05 m/s, got {self.speed}"),
            (0.1 <= self.step_length <= 1.5, f"step_length must be in [0.1, 1.5] m, got {self.step_length}"),
            (0.0 <= self.step_width <= 0.5, f"step_width must be in [0, 0.5] m, got {self.step_width}"),
            (0.5 < self.stance_fraction < 0.8, f"stance_fraction must be in (0.5, 0.8), got {self.stance_fraction}"),
            (0.0 < self.leg_radius < 0.2, f"leg_radius must be in (0, 0.2) m, got {self.leg_radius}"),
            (self.standing_before >= 0 and self.standing_after >= 0, "standing times must be >= 0"),
            (self.first_side in SIDES, f"first_side must be 'left' or 'right', got {self.first_side!r}"),
            (0.0 <= self.variability < 0.1, f"variability (CV) must be in [0, 0.1), got {self.variability}"),
            (0.0 < self.stance_creep < self.step_length,
             f"stance_creep must be in (0, step_length), got {self.stance_creep}"),
            (1.5 <= self.swing_peak_ratio <= 4.0, f"swing_peak_ratio must be in [1.5, 4], got {self.swing_peak_ratio}"),
            ((self.n_strides is None) != (self.distance is None), "give exactly one of n_strides or distance"),
            (self.n_strides is None or self.n_strides >= 1, f"n_strides must be >= 1, got {self.n_strides}"),
            (self.distance is None or self.distance >= 2 * self.step_length,
             f"distance must be at least two steps ({2 * self.step_length} m), got {self.distance}"),
            (all(math.isfinite(float(v)) for v in (*self.start, self.heading)), "start and heading must be finite"),
        ]
        return next((msg for ok, msg in checks if not ok), None)

    @property
    def step_time(self) -> float:
        """Time of one step (s): step length over speed."""
        return self.step_length / self.speed

    @property
    def n_walking_steps(self) -> int:
        """Regular steps, not counting the closing step that brings the feet together."""
        if self.n_strides is not None:
            return 2 * int(self.n_strides)
        assert self.distance is not None   # exactly one of n_strides and distance (checked)
        return max(2, int(round(float(self.distance) / self.step_length)))


@dataclass(frozen=True)
class Contact:
    """Foot contact: the instant of minimum shin speed within a stance, and where the shin is."""

    side: str
    t: float
    x: float
    y: float


@dataclass(frozen=True)
class Stance:
    """One stance phase: heel strike (or start of standing) to toe-off (or end of the walk)."""

    side: str
    t_on: float
    t_off: float
    contact: Contact


@dataclass(frozen=True)
class StepTruth:
    """GAITRite-style step parameters (gait-background.md §1.2) of the step ending at ``t``.

    step_length: along the opposite foot's line of progression (LoP), from the
    previous opposite contact to this one; step_width: perpendicular distance of
    this contact from that LoP; stride_length: distance to the previous contact
    of the same side.  NaN where a needed contact does not exist.
    """

    side: str
    t: float
    x: float
    y: float
    step_length: float
    stride_length: float
    step_time: float
    stride_time: float
    step_width: float


@dataclass
class _Timeline:
    """Footfall k = 1..n (0 = standing): heel-strike time, forward anchor, half width."""

    durations: np.ndarray
    hs: np.ndarray
    anchor: np.ndarray
    widths: np.ndarray
    t_go: float
    stop_half: float


@dataclass
class _Knots:
    """Per-leg quintic Hermite knots in walk coordinates (u forward, w lateral-left)."""

    t: list[float] = field(default_factory=list)
    u: list[list[float]] = field(default_factory=list)   # [pos, vel, acc]
    w: list[list[float]] = field(default_factory=list)

    def add(self, t: float, u: tuple[float, float, float], w: tuple[float, float, float]) -> None:
        if self.t and t <= self.t[-1]:
            raise ValueError(f"gait timing collapsed: knot at {t:.4f} s not after {self.t[-1]:.4f} s")
        self.t.append(float(t))
        self.u.append(list(u))
        self.w.append(list(w))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.asarray(self.t), np.asarray(self.u), np.asarray(self.w)


def consistent_mid_velocity(distance: float, half: float, v0: float, v1: float,
                            a0: float, a1: float) -> float:
    """Velocity of a zero-acceleration mid knot that makes both halves of an
    interval exact integrals of a cubic velocity Hermite:
    D = g(v0 + v1)/2 + g*vm + g^2 (a0 - a1)/12 with g the half duration."""
    return (distance - half * (v0 + v1) / 2.0 - half * half * (a0 - a1) / 12.0) / half


def half_displacement(half: float, v0: float, v1: float, a0: float, a1: float) -> float:
    """Integral over ``half`` of the cubic velocity Hermite (v0, a0) -> (v1, a1)."""
    return half * (v0 + v1) / 2.0 + half * half * (a0 - a1) / 12.0


def steady_boundary(spec: WalkSpec, slope_ratio: float = 2.0) -> tuple[float, float]:
    """Shin speed and acceleration at heel strike / toe-off of a steady stride.

    Solves, for (v_b, v_min, a_b), the two displacement equations (stance
    creep c, swing length 2*step - c) with the swing peak fixed at
    ``swing_peak_ratio * speed`` and the heel-strike slope ``slope_ratio`` times
    the mean slope of the half stance (< 3 keeps each half monotone)."""
    d = spec.step_time
    h = spec.stance_fraction * d          # half stance
    g = (1.0 - spec.stance_fraction) * d  # half swing
    c = spec.stance_creep
    swing = 2.0 * spec.step_length - c
    vp = spec.swing_peak_ratio * spec.speed
    # c = h(vb+vmin) - h^2 a/6 ;  swing = g(vb+vp) + g^2 a/6 ;  a h = k (vb - vmin)
    a_mat = np.array([[h, h, -h * h / 6.0], [g, 0.0, g * g / 6.0], [-slope_ratio, slope_ratio, h]])
    vb, vmin, alpha = np.linalg.solve(a_mat, [c, swing - g * vp, 0.0])
    if vmin <= 0.0 or vb <= vmin or alpha > 3.0 * (vp - vb) / g:
        raise ValueError(f"WalkSpec rejected: speed {spec.speed} m/s, step {spec.step_length} m, creep "
                         f"{spec.stance_creep} m and swing peak {spec.swing_peak_ratio}x give no smooth "
                         f"stance/swing profile (v_b={vb:.2f}, v_min={vmin:.2f} m/s); adjust them")
    return float(vb), float(alpha)


def quintic_hermite(t: np.ndarray, kt: np.ndarray, kp: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Evaluate a quintic Hermite spline (knot times ``kt``, rows [pos, vel, acc])
    or its first derivative at ``t``; constant outside the knots."""
    t = np.asarray(t, dtype=float)
    tc = np.clip(t, kt[0], kt[-1])
    i = np.clip(np.searchsorted(kt, tc, side="right") - 1, 0, len(kt) - 2)
    h = kt[i + 1] - kt[i]
    s = (tc - kt[i]) / h
    p0, v0, a0 = kp[i, 0], kp[i, 1] * h, kp[i, 2] * h * h
    p1, v1, a1 = kp[i + 1, 0], kp[i + 1, 1] * h, kp[i + 1, 2] * h * h
    s2, s3 = s * s, s * s * s
    if deriv == 0:
        h00 = 1 - 10 * s3 + 15 * s3 * s - 6 * s3 * s2
        h10 = s - 6 * s3 + 8 * s3 * s - 3 * s3 * s2
        h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s3 * s - 0.5 * s3 * s2
        h01 = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
        h11 = -4 * s3 + 7 * s3 * s - 3 * s3 * s2
        h21 = 0.5 * s3 - s3 * s + 0.5 * s3 * s2
        out = h00 * p0 + h10 * v0 + h20 * a0 + h01 * p1 + h11 * v1 + h21 * a1
        return out
    d00 = -30 * s2 + 60 * s3 - 30 * s2 * s2
    d10 = 1 - 18 * s2 + 32 * s3 - 15 * s2 * s2
    d20 = s - 4.5 * s2 + 6 * s3 - 2.5 * s2 * s2
    d01 = -d00
    d11 = -12 * s2 + 28 * s3 - 15 * s2 * s2
    d21 = 1.5 * s2 - 4 * s3 + 2.5 * s2 * s2
    out = (d00 * p0 + d10 * v0 + d20 * a0 + d01 * p1 + d11 * v1 + d21 * a1) / h
    return np.where((t < kt[0]) | (t > kt[-1]), 0.0, out)


class Walker:
    """The two shins of a person walking ``spec``; standing starts at ``t0``."""

    def __init__(self, spec: WalkSpec, t0: float = 0.0) -> None:
        self.spec = spec
        self.t0 = float(t0)
        self._heading = np.array([math.cos(spec.heading), math.sin(spec.heading)])
        self._left = np.array([-self._heading[1], self._heading[0]])
        self._origin = np.asarray(spec.start, dtype=float)
        self._build()

    # ----------------------------------------------------------------- public
    @property
    def t_end(self) -> float:
        """End of the standing after the walk."""
        return self._t_rest_end + self.spec.standing_after

    @property
    def duration(self) -> float:
        """Length of the walk (s), from t0 to t_end."""
        return self.t_end - self.t0

    def positions(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """World shin-centre positions {'left': (n, 2), 'right': (n, 2)} at times ``t``."""
        return {side: self._world(t, side, 0) for side in SIDES}

    def velocities(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """World shin-centre velocities {'left': (n, 2), 'right': (n, 2)} at times ``t``."""
        return {side: self._world(t, side, 1) for side in SIDES}

    def stances(self) -> list[Stance]:
        """The stance phases of both feet, in time order."""
        return list(self._stances)

    def contacts(self) -> list[Contact]:
        """Foot contacts of all stances that follow a swing, in time order."""
        return [s.contact for s in self._stances if s.t_on > self.t0 + self.spec.standing_before - 1e-12]

    def steps(self) -> list[StepTruth]:
        """Step parameters of every contact that has a previous opposite contact."""
        return steps_from_contacts(self.contacts())

    def distance(self) -> float:
        """Distance between the standing positions (mid-point of the shins) before and after."""
        ends = self.positions(np.array([self.t0, self.t_end]))
        mid = (ends["left"] + ends["right"]) / 2.0
        return float(np.linalg.norm(mid[1] - mid[0]))

    def spec_dict(self) -> dict:
        """The walk's specification as a plain dict (for the truth file)."""
        return asdict(self.spec)

    # ---------------------------------------------------------------- private
    def _world(self, t: np.ndarray, side: str, deriv: int) -> np.ndarray:
        kt, ku, kw = self._knots[side]
        t = np.atleast_1d(np.asarray(t, dtype=float))
        u = quintic_hermite(t, kt, ku, deriv)
        w = quintic_hermite(t, kt, kw, deriv)
        base = self._origin if deriv == 0 else np.zeros(2)
        return base + u[:, None] * self._heading + w[:, None] * self._left

    def _build(self) -> None:
        spec = self.spec
        rng = np.random.default_rng(spec.seed)
        n = spec.n_walking_steps + 1                 # + the closing step
        cv = spec.variability
        durations = spec.step_time * (1.0 + cv * rng.standard_normal(n + 3))
        lengths = spec.step_length * (1.0 + cv * rng.standard_normal(n))
        lengths[-1] *= 0.5                           # closing step: half a step, then stand
        widths = spec.step_width / 2.0 + cv * spec.step_width * rng.standard_normal(n)
        t_go = self.t0 + spec.standing_before
        hs = np.empty(n + 1)                         # heel-strike times of footfalls 1..n
        hs[0] = t_go
        hs[1] = t_go + (1.0 - spec.stance_fraction) * (durations[1] + durations[2])
        for k in range(2, n + 1):
            hs[k] = hs[k - 1] + durations[k]
        timeline = _Timeline(durations=durations, hs=hs, anchor=np.concatenate(([0.0], np.cumsum(lengths))),
                             widths=np.concatenate(([spec.step_width / 2.0], widths)), t_go=t_go,
                             stop_half=spec.stance_fraction * spec.step_time)
        self._t_rest_end = float(hs[n] + timeline.stop_half)
        other = {"left": "right", "right": "left"}
        side_of = [spec.first_side if k % 2 == 1 else other[spec.first_side] for k in range(n + 1)]
        knots: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        pending: list[tuple[str, float, float, float | None]] = []
        for side in SIDES:
            feet = [k for k in range(1, n + 1) if side_of[k] == side]
            kn, stances = self._leg_knots(side, feet, timeline)
            knots[side] = kn.arrays()
            pending += stances
        self._knots = knots
        resolved = [Stance(side, t_on, t_off, self._contact_at(
            side, t_rest if t_rest is not None else self._min_speed_time(side, t_on, t_off)))
            for side, t_on, t_off, t_rest in pending]
        self._stances = sorted(resolved, key=lambda s: s.contact.t)
        self._check_physical()

    def _leg_knots(self, side: str, feet: list[int], tl: "_Timeline"
                   ) -> tuple[_Knots, list[tuple[str, float, float, float | None]]]:
        """Knots of one leg: rest, (trailing leg: creep to toe-off), then per
        footfall swing -> heel strike -> stance -> toe-off, and rest after the last.
        Returns the knots and the stances as (side, t_on, t_off, rest time or None)."""
        spec = self.spec
        beta, c = spec.stance_fraction, spec.stance_creep
        vb, alpha = steady_boundary(spec)
        sign = 1.0 if side == "left" else -1.0
        kn = _Knots()
        stances: list[tuple[str, float, float, float | None]] = []
        w0 = sign * tl.widths[0]
        kn.add(self.t0 - 1.0, (0.0, 0.0, 0.0), (w0, 0.0, 0.0))
        kn.add(tl.t_go, (0.0, 0.0, 0.0), (w0, 0.0, 0.0))
        prev = (tl.t_go, 0.0, 0.0, 0.0, w0)                          # t, u, v, a, w
        if side != spec.first_side:                                 # trailing leg creeps c/2 until toe-off
            t_off = tl.hs[1] + (2 * beta - 1) * tl.durations[2]
            self._mid(kn, tl.t_go, t_off, 0.0, c / 2.0, 0.0, vb, 0.0, alpha, w0, w0, 0.0)
            kn.add(t_off, (c / 2.0, vb, alpha), (w0, 0.0, 0.0))
            stances.append((side, self.t0, t_off, tl.t_go))
            prev = (t_off, c / 2.0, vb, alpha, w0)
        else:
            stances.append((side, self.t0, tl.t_go, tl.t_go))
        for j, k in enumerate(feet):
            t_on, u_on, w_on = float(tl.hs[k]), tl.anchor[k] - c / 2.0, sign * tl.widths[k]
            self._mid(kn, prev[0], t_on, prev[1], u_on, prev[2], vb, prev[3], -alpha, prev[4], w_on,
                      sign * spec.swing_arc)
            kn.add(t_on, (u_on, vb, -alpha), (w_on, 0.0, 0.0))
            if j == len(feet) - 1:                                  # last footfall: come to rest on it
                t_rest = t_on + tl.stop_half
                self._mid(kn, t_on, t_rest, u_on, tl.anchor[k], vb, 0.0, -alpha, 0.0, w_on, w_on, 0.0)
                kn.add(t_rest, (tl.anchor[k], 0.0, 0.0), (w_on, 0.0, 0.0))
                kn.add(self.t_end + 1.0, (tl.anchor[k], 0.0, 0.0), (w_on, 0.0, 0.0))
                stances.append((side, t_on, self.t_end, t_rest))
                break
            t_off = t_on + beta * (tl.durations[k + 1] + tl.durations[k + 2])
            u_off = tl.anchor[k] + c / 2.0
            self._mid(kn, t_on, t_off, u_on, u_off, vb, vb, -alpha, alpha, w_on, w_on, 0.0)
            kn.add(t_off, (u_off, vb, alpha), (w_on, 0.0, 0.0))
            stances.append((side, t_on, float(t_off), None))
            prev = (float(t_off), u_off, vb, alpha, w_on)
        return kn, stances

    def _mid(self, kn: _Knots, ta: float, tb: float, ua: float, ub: float, va: float, vb: float,
             aa: float, ab: float, wa: float, wb: float, arc: float) -> float:
        """Add the zero-acceleration mid knot of interval [ta, tb]; returns its time."""
        g = (tb - ta) / 2.0
        vm = consistent_mid_velocity(ub - ua, g, va, vb, aa, ab)
        um = ua + half_displacement(g, va, vm, aa, 0.0)
        wm = (wa + wb) / 2.0 + arc
        wvm = 1.875 * (wb - wa) / (tb - ta)
        kn.add(ta + g, (um, vm, 0.0), (wm, wvm, 0.0))
        return ta + g

    def _min_speed_time(self, side: str, t_on: float, t_off: float) -> float:
        """Instant of minimum shin speed in [t_on, t_off]: 1 ms grid, then a bounded refinement."""
        grid = np.linspace(t_on, t_off, max(3, int((t_off - t_on) / 1e-3) + 1))
        speed = np.linalg.norm(self._world(grid, side, 1), axis=1)
        i = int(np.argmin(speed))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        res = minimize_scalar(lambda x: float(np.linalg.norm(self._world(np.array([x]), side, 1)[0])),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
        return float(res.x) if res.fun <= speed[i] else float(grid[i])

    def _contact_at(self, side: str, t: float) -> Contact:
        p = self._world(np.array([t]), side, 0)[0]
        return Contact(side, float(t), float(p[0]), float(p[1]))

    def _check_physical(self) -> None:
        t = np.linspace(self.t0, self.t_end, int(200 * self.duration) + 2)
        for side in SIDES:
            kt, ku, _ = self._knots[side]
            v = quintic_hermite(t, kt, ku, 1)
            if v.min() < -1e-3 * self.spec.speed:
                raise ValueError(f"WalkSpec rejected: the {side} shin would move backwards "
                                 f"({v.min():.3f} m/s); check timing, creep and step length")


def steps_from_contacts(contacts: list[Contact]) -> list[StepTruth]:
    """GAITRite definitions (§1.2) applied to a time-ordered contact list."""
    out: list[StepTruth] = []
    pts = np.array([[c.x, c.y] for c in contacts])
    for k, cur in enumerate(contacts):
        prev_opp = next((j for j in range(k - 1, -1, -1) if contacts[j].side != cur.side), None)
        if prev_opp is None:
            continue
        next_opp = next((j for j in range(k + 1, len(contacts)) if contacts[j].side != cur.side), None)
        before_opp = next((j for j in range(prev_opp - 1, -1, -1) if contacts[j].side != cur.side), None)
        prev_same = next((j for j in range(k - 1, -1, -1) if contacts[j].side == cur.side), None)
        pair = (prev_opp, next_opp) if next_opp is not None else (before_opp, prev_opp)
        if pair[0] is not None and pair[1] is not None:
            lop = pts[pair[1]] - pts[pair[0]]
            lop = lop / np.linalg.norm(lop)
        elif prev_same is not None:
            lop = (pts[k] - pts[prev_same]) / np.linalg.norm(pts[k] - pts[prev_same])
        else:
            lop = (pts[k] - pts[prev_opp]) / max(np.linalg.norm(pts[k] - pts[prev_opp]), 1e-12)
        rel = pts[k] - pts[prev_opp]
        step_length = float(rel @ lop)
        width = float(abs(rel[0] * lop[1] - rel[1] * lop[0]))
        stride = float(np.linalg.norm(pts[k] - pts[prev_same])) if prev_same is not None else math.nan
        stride_t = cur.t - contacts[prev_same].t if prev_same is not None else math.nan
        out.append(StepTruth(cur.side, cur.t, cur.x, cur.y, step_length, stride, cur.t - contacts[prev_opp].t,
                             stride_t, width))
    return out
