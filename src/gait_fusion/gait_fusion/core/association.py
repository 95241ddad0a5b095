"""Side association before smoothing: every fused observation is checked
against both legs' current estimates with a Mahalanobis gate, so that one
sensor's left/right confusion does not tear a trajectory.

Each leg's estimate is a constant-velocity prediction from its last accepted
observations.  Its covariance is the last observation's covariance plus the
unmodelled acceleration ``(a_max dt^2 / 2)^2 I`` and the velocity estimate's
error propagated over dt.

The detector's side label g with confidence c (>= the decoder's 0.9) is a
prior: in Mahalanobis^2 units (-2 ln of a likelihood ratio) it is worth the
margin ``m = 2 ln(c / (1 - c))``, c capped at ``max_confidence`` (a confident
label can still be wrong after a crossing).  The gate decides:

* g is kept when it passes the gate and d2_other >= d2_g - m,
* the other side is taken when it passes the gate otherwise (relabelled),
* an observation neither leg can explain is dropped (counted, never silently
  merged).

An unlabelled observation (c below the decoder's threshold, its guess g a
coin that is right with probability c) joins the leg that is decisively
nearer or the only one that passes the gate and can reach it; failing those,
the guessed leg when only it passes the gate; forwards, then backwards in
time.  (Comparing the legs by likelihood, d2 + ln det S, was tried and
rejected: the ln det term hands every crossing observation to the tighter
stance-leg prediction, one-LiDAR step lengths went from 3 to 200 mm RMSE.)

The sweep decides which observations belong together; which of the two tracks
is the left leg is then the detectors' vote (prior margins, per segment
between moments when neither leg has an estimate), so a sensor whose labels
are all swapped is outvoted even when its observation comes first.

An observation of a leg without an estimate younger than ``reset_gap`` keeps its label.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gait_fusion.core.combination import LEFT, RIGHT, UNKNOWN, FusedObservations

CHI2_2DOF_999 = 13.82  # 99.9 % gate for a 2-D Gaussian
SURE_MARGIN = 1e-9
"""d2 units: below its prior margin by this much, an observation keeps its label
whatever the other leg's d2 (>= 0 up to rounding), which is then not computed"""


@dataclass(frozen=True)
class AssociationConfig:
    """Side association settings: Mahalanobis gate, confidence cap of the label prior, unmodelled acceleration, velocity baseline."""
    gate: float = CHI2_2DOF_999
    max_confidence: float = 0.95
    """Cap on the side confidence turned into a prior (margin 2 ln(c/(1-c)) = 5.9 d^2 at 0.95)."""
    max_acceleration: float = 60.0
    """m/s^2: bound on the shin's unmodelled acceleration (swing onset / landing)."""
    velocity_baseline: float = 0.05
    """s: minimum time between the two observations that estimate a leg's velocity."""
    reset_gap: float = 0.4
    """s: an estimate older than this is forgotten."""
    max_speed: float = 5.0
    """m/s: bound on the shin's speed (swing peaks are ~3-4 m/s)."""
    unknown_radius: float = 0.1
    """m: an unlabelled observation joins the nearer predicted leg if within this distance ..."""
    unknown_ratio: float = 0.5
    """... and at most this fraction of its distance to the other leg."""
    centre_error: float = 0.015
    """m (1 sigma, each axis): the error of a leg centre beyond its fit's covariance,
    which holds only the range noise.  A centre is also off by the leg radius's
    error along the line of sight (the model's radius against the walker's, up to
    ~1 cm), by a cluster cut at an edge or at a turn's seam (a leg straddling two
    turns is fitted twice, 2 cm apart, 0.3 ms apart), and, between sensors, by the
    calibration's residual (~1 cm).  Without it a stance leg's prediction from ~1
    mm fits rejected such a centre (d2 ~10-1000) while the other leg, unobserved for
    0.1 s, took it in its 0.3 m gate: false contacts of a standing leg."""

    def __post_init__(self) -> None:
        if not 0.5 < self.max_confidence < 1.0:
            raise ValueError(f"association max_confidence must be in (0.5, 1), got {self.max_confidence}")
        for name in ("gate", "max_acceleration", "velocity_baseline", "reset_gap",
                     "max_speed", "unknown_radius", "unknown_ratio", "centre_error"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"association {name} must be > 0, got {v}")


    def prior_margins(self, confidence: np.ndarray) -> np.ndarray:
        """2 ln(c / (1 - c)) per observation, c clipped to [0.5, max_confidence]."""
        c = np.clip(np.asarray(confidence, dtype=np.float64), 0.5, self.max_confidence)
        return 2.0 * np.log(c / (1.0 - c))


@dataclass
class AssociationReport:
    """What the association did: observations kept, relabelled, dropped and assigned from unknown, with the indices."""
    kept: int = 0
    relabelled: int = 0
    dropped: int = 0
    assigned_unknown: int = 0
    relabelled_index: list[int] = field(default_factory=list)
    dropped_index: list[int] = field(default_factory=list)
    backward_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """times of the unlabelled observations the forward sweep left, decided by the backward
    sweep (joined or dropped): their side reads the observations after them"""


class _LegTrack:
    """Last accepted observations of one leg as plain floats (t, x, y, pxx, pxy, pyy):
    the sweep is sequential, so scalar arithmetic beats numpy calls here.  The
    velocity estimate depends only on the history, so it is worked out once per
    accepted observation, not per prediction."""

    def __init__(self, cfg: AssociationConfig) -> None:
        self.history: list[tuple[float, float, float, float, float, float]] = []
        self.cfg = cfg
        self._velocity: tuple[float, float, float, float, float, float] | None = None
        """(vx, vy, pxx0 + pxx1, pxy0 + pxy1, pyy0 + pyy1, baseline^2) from the last
        observation and the latest one at least velocity_baseline before it."""

    def predict(self, t: float) -> tuple[float, float, float, float, float] | None:
        """(x, y, pxx, pxy, pyy) of the constant-velocity prediction at t, or None."""
        if not self.history:
            return None
        cfg = self.cfg
        t1, x1, y1, a1, b1, d1 = self.history[-1]
        dt = t - t1
        if dt > cfg.reset_gap:
            return None
        vel = self._velocity
        if vel is not None:
            vx, vy, a, b, d, base2 = vel
            k = dt * dt / base2
            av, bv, dv = a * k, b * k, d * k
        else:
            vx = vy = 0.0
            av = dv = (cfg.max_speed * dt) ** 2
            bv = 0.0
        q = (0.5 * cfg.max_acceleration * dt * dt) ** 2
        return x1 + vx * dt, y1 + vy * dt, a1 + av + q, b1 + bv, d1 + dv + q

    def age(self, t: float) -> float:
        return t - self.history[-1][0] if self.history else np.inf

    def distance(self, t: float, c: Sequence[float], pred: tuple | None) -> float:
        """Euclidean distance to the nearer of the constant-velocity prediction and
        the last position (a leg starting or ending a swing)."""
        if pred is None:
            return np.inf
        last = self.history[-1]
        return min(math.hypot(c[0] - pred[0], c[1] - pred[1]), math.hypot(c[0] - last[1], c[1] - last[2]))

    def accept(self, t: float, c: list[float], p: tuple[float, float, float], horizon: float) -> None:
        """``p`` = (pxx, pxy, pyy) of the observation's covariance."""
        history = self.history
        history.append((t, c[0], c[1], p[0], p[1], p[2]))
        while len(history) > 2 and t - history[1][0] > horizon:
            history.pop(0)
        t1, x1, y1, a1, b1, d1 = history[-1]
        self._velocity = None
        for j in range(len(history) - 2, -1, -1):
            t0, x0, y0, a0, b0, d0 = history[j]
            base = t1 - t0
            if base >= self.cfg.velocity_baseline:
                self._velocity = ((x1 - x0) / base, (y1 - y0) / base, a1 + a0, b1 + b0, d1 + d0, base * base)
                break


def _d2(pred: tuple | None, c: list[float], p: tuple[float, float, float]) -> float:
    """Mahalanobis^2 of c against the prediction, covariance pred + P (closed-form 2x2;
    ``p`` = (pxx, pxy, pyy))."""
    if pred is None:
        return np.inf
    rx, ry = c[0] - pred[0], c[1] - pred[1]
    a, b, d = pred[2] + p[0], pred[3] + p[1], pred[4] + p[2]
    det = a * d - b * b
    return (d * rx * rx - 2 * b * rx * ry + a * ry * ry) / det


def _gated_side(guess: int, margin: float, d2: Sequence[float], gate: float) -> int | None:
    """The side the gate and the guess's prior choose, or None when neither leg passes."""
    other = RIGHT if guess == LEFT else LEFT
    if d2[guess] <= gate and d2[other] >= d2[guess] - margin:
        return guess
    return other if d2[other] <= gate else None


def _unlabelled_side(ti: float, c: list[float], d2: Sequence[float],
                     pred: Sequence[tuple[float, float, float, float, float] | None], tracks: Sequence[_LegTrack],
                     cfg: AssociationConfig) -> int | None:
    """Distance rules for an observation without a usable guess: decisively nearer,
    or the only leg that passes the gate and can reach it."""
    e = [tracks[s].distance(ti, c, pred[s]) for s in (LEFT, RIGHT)]
    best = LEFT if e[LEFT] <= e[RIGHT] else RIGHT
    fits = [s for s in (LEFT, RIGHT) if d2[s] <= cfg.gate]
    if e[best] <= cfg.unknown_radius and e[best] <= cfg.unknown_ratio * e[1 - best]:
        return best
    if (len(fits) == 1 and pred[1 - fits[0]] is not None  # only one leg can explain it ...
            and e[fits[0]] <= cfg.unknown_radius + cfg.max_speed * tracks[fits[0]].age(ti)):  # ... and reach it
        return fits[0]
    return None


def _sweep(t: np.ndarray, centre: np.ndarray, cov: np.ndarray, side: np.ndarray, guess: np.ndarray,
           margin: np.ndarray, cfg: AssociationConfig, report: AssociationReport, decide: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """One pass in the order given; ``decide`` marks the observations whose
    label is checked (the others only feed the tracks).  Returns the keep mask
    and each observation's segment (a new one whenever neither leg has an
    estimate), and updates ``side`` in place."""
    tracks = [_LegTrack(cfg), _LegTrack(cfg)]  # indexed by LEFT, RIGHT (0, 1)
    keep = np.ones(len(t), dtype=bool)
    segment = np.zeros(len(t), dtype=np.int64)
    current = 0
    horizon = 2 * cfg.velocity_baseline
    centre, t = centre.tolist(), t.tolist()
    cov_terms = zip(cov[:, 0, 0].tolist(), cov[:, 0, 1].tolist(), cov[:, 1, 1].tolist())
    guess, margin, sides, decide = guess.tolist(), margin.tolist(), side.tolist(), decide.tolist()
    for i, p in enumerate(cov_terms):
        ti, c, own = t[i], centre[i], sides[i]
        if not decide[i]:
            if own != UNKNOWN:
                tracks[own].accept(ti, c, p, horizon)
            continue
        if own != UNKNOWN and (mine := tracks[own].predict(ti)) is not None:
            d2_own = _d2(mine, c, p)
            if d2_own <= cfg.gate and d2_own < margin[i] - SURE_MARGIN:
                # the other leg cannot take it (its d2 >= 0 > d2_own - margin): no need to predict it
                segment[i] = current
                report.kept += 1
                tracks[own].accept(ti, c, p, horizon)
                continue
        pred = [tracks[LEFT].predict(ti), tracks[RIGHT].predict(ti)]
        if pred[LEFT] is None and pred[RIGHT] is None:
            current += 1
        segment[i] = current
        d2 = [_d2(pred[LEFT], c, p), _d2(pred[RIGHT], c, p)]
        g = guess[i]
        if own != UNKNOWN:
            # nothing to check the label against: trust it
            chosen = own if pred[own] is None else _gated_side(own, margin[i], d2, cfg.gate)
        else:
            chosen = _unlabelled_side(ti, c, d2, pred, tracks, cfg)
            if chosen is None and g != UNKNOWN and d2[g] <= cfg.gate < d2[1 - g]:
                chosen = g  # the guessed leg is the only one that can explain it
        if chosen is None:
            keep[i] = False
            if own != UNKNOWN:
                report.dropped += 1
                report.dropped_index.append(i)
            continue
        if own == UNKNOWN:
            report.assigned_unknown += 1
        elif chosen == own:
            report.kept += 1
        else:
            report.relabelled += 1
            report.relabelled_index.append(i)
        side[i] = chosen
        tracks[chosen].accept(ti, c, p, horizon)
    return keep, segment


def _name_by_vote(side: np.ndarray, keep: np.ndarray, guess: np.ndarray, margin: np.ndarray,
                  segment: np.ndarray) -> None:
    """The gate decides which observations belong together; which track is the
    left leg is the detectors' vote: per segment, the sum of the kept
    observations' prior margins, + where the final side equals the guess, -
    where not.  A segment voting against its naming is swapped (in place)."""
    has_guess = keep & (guess != UNKNOWN)
    vote = np.where(side == guess, margin, -margin) * has_guess
    n = int(segment.max()) + 1 if len(segment) else 0
    against = np.bincount(segment, weights=vote, minlength=n) < 0
    flip = against[segment] & keep
    side[flip] = 1 - side[flip]


def settled_before(report: AssociationReport, end: float, cfg: AssociationConfig = AssociationConfig()) -> float:
    """The earliest observation time from which the association of observations up to
    ``end`` may still change when observations after ``end`` come (inf: none may).

    The forward sweep decides each observation from those before it; the backward sweep
    decides an unlabelled observation the forward one left from the legs' estimates after
    it, each built from accepted observations at most ``reset_gap`` after it (its nearest
    one) and the velocity baseline before that: a reach r = reset_gap + 2 velocity_baseline.
    Such a decision at t_i is not final while t_i + r > ``end`` or another one not final
    lies within (t_i, t_i + r] (whether that one joined changes the estimate at t_i).
    Limit: a leg's velocity estimate can reach further back when its observations are
    sparse (the history keeps two entries however far apart)."""
    reach = cfg.reset_gap + 2 * cfg.velocity_baseline
    bound = np.inf
    for t in np.sort(report.backward_t[report.backward_t <= end])[::-1]:
        if t + reach > min(end, bound):
            bound = float(t)
        else:
            break
    return bound


def associate(obs: FusedObservations, cfg: AssociationConfig = AssociationConfig()
              ) -> tuple[FusedObservations, AssociationReport]:
    """Repair or drop side labels (observations must be time-sorted); returns the
    kept observations with their final sides and a report.

    Every observation's guess and confidence weigh as a prior against the gate
    (module docstring).  Observations with side UNKNOWN that no guess places
    are assigned where they fit one leg decisively better: forwards, then
    backwards in time from the first labelled ones."""
    assert obs.guess is not None and obs.confidence is not None   # filled by FusedObservations.__post_init__
    side = obs.side.astype(np.int8).copy()
    report = AssociationReport()
    margin = cfg.prior_margins(obs.confidence)
    cov = obs.covariance + cfg.centre_error ** 2 * np.eye(2)
    keep, segment = _sweep(obs.t, obs.centre, cov, side, obs.guess, margin, cfg, report,
                           np.ones(len(obs), dtype=bool))
    pending = ~keep & (obs.side == UNKNOWN)
    if pending.any():
        rev = slice(None, None, -1)
        back = keep | pending
        idx = np.flatnonzero(back)[rev]
        sub_side = side[idx].copy()
        sub_keep, _ = _sweep(-obs.t[idx], obs.centre[idx], cov[idx], sub_side, obs.guess[idx],
                             margin[idx], cfg, report, pending[idx])
        side[idx] = sub_side
        keep[idx[sub_keep & pending[idx]]] = True
        report.backward_t = obs.t[pending]
    _name_by_vote(side, keep, obs.guess, margin, segment)
    labelled = keep & (obs.side != UNKNOWN)
    changed = labelled & (side != obs.side)
    report.relabelled, report.kept = int(changed.sum()), int((labelled & ~changed).sum())
    report.relabelled_index = np.flatnonzero(changed).tolist()
    unknown_left = ~keep & (obs.side == UNKNOWN)
    report.dropped += int(unknown_left.sum())
    report.dropped_index = sorted(report.dropped_index + np.flatnonzero(unknown_left).tolist())
    return obs.with_sides(side).select(keep), report
