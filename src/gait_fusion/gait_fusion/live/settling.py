"""When a sliding window's contact is final: the spline's edge influence from its own kernel.

A window's spline near its end is pulled by the data it does not have yet.  Data
after the window's end change the normal equations M X = b (eq. 39) only in the
rows of its last two knots L (the last piece holds the observations still to come
before the last knot; the pieces after it couple to the last knot alone).  So the
full solution is X' = X + M^-1 E_L u for some u, and the change at any knot j is

    X'_j - X_j = (M^-1)_jL (M^-1)_LL^-1 (X'_L - X_L),

an exact linear map of the change at the end (the banded system's kernel: it decays
geometrically with the distance from the end).  Read as a posterior (Gaussian data
with the covariances P_i, the penalty as the prior), the change at the end has a
covariance of at most (M^-1)_LL, and the change of the d-th derivative at time tau
a variance of at most

    c_d(tau)^T (M^-1)_.L (M^-1)_LL^-1 (M^-1)_L. c_d(tau)          (``edge_spread``)

with c_d(tau) the spline's d-th derivative at tau as a function of the knot states
(eq. 29).  It follows the data: a denser or more precise stream shortens it, one
sensor or a gap lengthens it.  A walk is no draw from the penalty's prior: the
actual change (window against the batch over all the data) was at most
``K_SIGMA`` times this spread (measured below).  A contact is final when its
events' values are, to a quarter of the live = batch tolerance (2 ms, 1 mm):
FC, FO (level crossings of the tangential acceleration: a change da of it moves
a crossing of the level l x the peak by at most (1 + l) da / slope) and the
anchor (positions), each at the latest instant it depends on (``ContactSettling``).

Measured ratio (window ends every 0.1 s, instants 0-0.6 s before them, over the
shipped walk and the family's sharp, asymmetric, stop_mid and shuffle walkers at
10 Hz per sensor, 2 mm noise): position 6.2, velocity 6.0, acceleration 6.7 with
three sensors (5.2 or less from 0.04 s back), 7.7 at most with one;
test_gait_fusion_settling.py checks the bound with three sensors and one.
Limit: where the accelerations are shallow the bound holds a contact longer than
a window can: on the tests' analytic walk (a_t rising at ~20 m/s^3 at FO) over
1.25 s, and a window 1 s past the acceleration peak still put FO 4 ms and the
anchor 0.7 mm from the batch's.  There ``event_lag_max`` releases the contact
(as the fixed rule did: FO within 2.1 ms, anchors within 0.7 mm on that walk).
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

from gait_fusion.core.events import CLOSING_FC_LEVEL, FC_LEVEL, FO_LEVEL, SLOW_SPEED
from gait_fusion.core.spline import DIM, KNOT, STATE, SplineSmoother, SplineTrajectory, equilibrate
from gait_fusion.core.steps import REST_AVERAGE, Contact

K_SIGMA = 8.0
"""actual change of a window's spline / its edge spread, at most (module docstring: 7.7)"""
TIME_TOL = 1.0e-3
"""s: FC and FO final to a quarter of the live = batch tolerance (2 ms)"""
POSITION_TOL = 0.5e-3
"""m: positions final to a quarter of the live = batch tolerance (1 mm)"""
MIN_SLOPE = 1.0
"""m/s^3: the slope of the tangential acceleration taken at least at a crossing (FC, FO
lie on the flanks of its peaks: 300-1000 m/s^3 on the walker family, 50-90 on the
shipped walk, ~20 on the analytic walk of the tests)"""
RATE_HZ = 200.0
"""the grid the spread and the slopes are evaluated on (steps.speed_grid's rate)"""


def edge_kernel(smoother: SplineSmoother, t: np.ndarray, centres: np.ndarray,
                covs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(knots, (M^-1)_.L, (M^-1)_LL) of the normal equations of ``smoother.fit(t,
    centres, covs)``, L the last two knots' 16 unknowns: the change data after the last
    observation make to the states is (M^-1)_.L (M^-1)_LL^-1 times the change of the
    last two knots' states (module docstring)."""
    knots, banded, _ = smoother.normal_equations(t, centres, covs)
    scaled, d = equilibrate(banded)
    factor = cholesky_banded(scaled, lower=False)
    n = banded.shape[1]
    m = min(2 * KNOT, n)
    unit = np.zeros((n, m))
    unit[n - m + np.arange(m), np.arange(m)] = 1.0
    y = d[:, None] * cho_solve_banded((factor, False), d[:, None] * unit)
    return knots, y, y[n - m:]


def edge_spread(smoother: SplineSmoother, t: np.ndarray, centres: np.ndarray, covs: np.ndarray,
                tau: np.ndarray, derivatives: Sequence[int] = (0, 2)) -> np.ndarray:
    """(len(derivatives), len(tau)) standard deviation of the change that data after
    the last observation can still make to the fitted spline's derivatives at ``tau``
    (module docstring; the norm over x and y)."""
    knots, y, s = edge_kernel(smoother, t, centres, covs)
    m = s.shape[0]
    w = np.linalg.cholesky(np.linalg.inv(s))             # (M^-1)_LL^-1 = W W^T
    z = (y @ w).reshape(len(knots), STATE, DIM * m)      # m spline "trajectories" side by side
    first = max(int(np.searchsorted(knots, float(np.min(tau)), side="right")) - 2, 0)
    basis = SplineTrajectory(knots[first:], z[first:])
    out = np.empty((len(derivatives), len(tau)))
    for i, r in enumerate(derivatives):
        g = basis.evaluate(tau, r).reshape(len(tau), DIM, m)
        out[i] = np.sqrt(np.einsum("nxl,nxl->n", g, g))
    return out


def tangential_acceleration(traj: SplineTrajectory, t: np.ndarray) -> np.ndarray:
    """d|v|/dt = v . a / |v| of ``traj`` at ``t`` (events.tangential_acceleration)."""
    v, a = traj.velocity(t), traj.evaluate(t, 2)
    return np.einsum("ij,ij->i", v, a) / np.maximum(np.linalg.norm(v, axis=1), 1e-9)


def crossing_slope(traj: SplineTrajectory, at: float) -> float:
    """|d a_t / dt| at ``at`` (central difference over one grid step), at least MIN_SLOPE."""
    h = 1.0 / RATE_HZ
    a = tangential_acceleration(traj, np.array([at - h, at + h]))
    return max(abs(float(a[1] - a[0])) / (2 * h), MIN_SLOPE)


def _first_after(traj: SplineTrajectory, t0: float) -> tuple[float, float]:
    """After ``t0`` (FO): the first maximum of the tangential acceleration (the next
    swing's acceleration peak, whose half FO's level is) and the first instant the shin
    is as fast as events.SLOW_SPEED (the anchor weights only the slower instants);
    the trajectory's end for either not in it."""
    t = np.arange(np.ceil(t0 * RATE_HZ), np.floor(traj.t_end * RATE_HZ) + 1) / RATE_HZ
    if len(t) < 3:
        return traj.t_end, traj.t_end
    a = tangential_acceleration(traj, t)
    top = np.flatnonzero((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:])) + 1
    fast = np.flatnonzero(np.linalg.norm(traj.velocity(t), axis=1) >= SLOW_SPEED)
    return (float(t[top[0]]) if len(top) else traj.t_end), (float(t[fast[0]]) if len(fast) else traj.t_end)


Spread = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(tau, position sd, velocity sd, acceleration sd) of a window on the 200 Hz grid
(``edge_spread`` with derivatives 0, 1, 2)"""


def _shifts(longest: float) -> np.ndarray:
    """Leads of later window ends over this one, 0 to ``longest``, on the 200 Hz grid."""
    return np.arange(0.0, longest + 0.5 / RATE_HZ, 1.0 / RATE_HZ)


def _spread_at(spread: Spread, derivative: int, x: float, shift: np.ndarray) -> np.ndarray:
    """K_SIGMA times the spread of ``derivative`` at ``x`` in the windows ending ``shift``
    after this one (a later window's spread at x is this one's at x minus its lead)."""
    return K_SIGMA * np.interp(x - shift, spread[0], spread[1 + derivative], left=0.0, right=np.inf)


def _first_final(end: float, shift: np.ndarray, bad: np.ndarray) -> float:
    """The window end from the first lead after the last one at which something is not final."""
    last = np.flatnonzero(bad)
    return end + (float(shift[last[-1]]) + 1.0 / RATE_HZ if len(last) else 0.0)


class ContactSettling:
    """When one contact's place and events are final, read off a window's spread on
    the 200 Hz grid (which depends on the distance from the window's end):
    ``place_end`` and ``release_end`` share the leads, the instants after FO and the
    place's bound, each computed once."""

    def __init__(self, c: Contact, traj: SplineTrajectory, spread: Spread, longest: float) -> None:
        self.c, self.traj, self.spread = c, traj, spread
        self.shift = _shifts(longest)

    @cached_property
    def after(self) -> tuple[float, float] | None:
        """``_first_after`` the contact's FO, None without one."""
        return _first_after(self.traj, self.c.fo_t) if np.isfinite(self.c.fo_t) else None

    @cached_property
    def place_unsettled(self) -> np.ndarray:
        """Per lead: whether the place can still move by more than POSITION_TOL."""
        return _place_unsettled(self.c, self.spread, self.shift, self.after)

    def release_end(self, end: float) -> float:
        """The earliest window end from which the contact's events are final (at most
        ``end`` + ``longest``).  Final: K_SIGMA times the spread at most TIME_TOL for
        FC and FO (a crossing of the level ``level`` x the peak moves by (da(crossing) +
        level da(peak)) / slope: events.FO_LEVEL for FO, FC_LEVEL for FC, CLOSING_FC_LEVEL
        for a closing contact's) and at most POSITION_TOL for the position (``place_end``)."""
        c, traj, spread, shift, after = self.c, self.traj, self.spread, self.shift, self.after
        bad = self.place_unsettled.copy()
        if after is not None:
            bad |= (_spread_at(spread, 2, c.fo_t, shift) + FO_LEVEL * _spread_at(spread, 2, after[0], shift)) \
                / crossing_slope(traj, c.fo_t) > TIME_TOL
        if np.isfinite(c.fc_t):
            level = FC_LEVEL if np.isfinite(c.fo_t) else CLOSING_FC_LEVEL
            bad |= (1.0 + level) * _spread_at(spread, 2, c.fc_t, shift) / crossing_slope(traj, c.fc_t) > TIME_TOL
        return _first_final(end, shift, bad)

    def place_end(self, end: float, level: float) -> float:
        """The earliest window end from which the contact's time ``t`` and place (x, y) --
        what its /gait/steps message carries -- are final (at most ``end`` + ``longest``;
        FC and FO may not be yet: ``release_end``).  The place: K_SIGMA times the
        position spread at most POSITION_TOL at the latest instant it depends on (the
        anchor: the first instant at SLOW_SPEED after FO; a closing contact's rest
        average, REST_AVERAGE[1] after it).  The time of a walking stance, t = (t_l +
        t_r) / 2, the crossings of the level thr = v_min + level (min(v_peak) - v_min)
        (steps.valley_crossings): a speed change ds moves a crossing x by (ds(x) + dthr)
        / |dv/dt(x)|, dthr at most (1 - level) ds(v_min) + level ds(lower peak)
        (``_level_spread``); so 0.5 sum_x (ds(x) + dthr) / |dv/dt(x)| <= TIME_TOL
        (``level``: StepConfig.valley_level).  Without its crossings (a closing contact,
        a stance cut by a half step or a gap) the time is final with the events
        (``release_end``)."""
        c = self.c
        if not (np.isfinite(c.valley_t[0]) and np.isfinite(c.next_swing_t)):
            return self.release_end(end)
        bad = self.place_unsettled | _time_unsettled(c, self.traj, self.spread, self.shift, level)
        return _first_final(end, self.shift, bad)


def _place_unsettled(c: Contact, spread: Spread, shift: np.ndarray, after: tuple[float, float] | None
                     ) -> np.ndarray:
    """Per lead of ``shift``: whether ``c``'s place can still move by more than POSITION_TOL
    (``after``: ``_first_after`` its FO, None without one)."""
    if after is not None:
        return _spread_at(spread, 0, after[1], shift) > POSITION_TOL
    return _spread_at(spread, 0, c.t + REST_AVERAGE[1] if np.isfinite(c.fc_t) else c.t, shift) > POSITION_TOL


def _time_unsettled(c: Contact, traj: SplineTrajectory, spread: Spread, shift: np.ndarray,
                    level: float) -> np.ndarray:
    """Per lead of ``shift``: whether the time of ``c`` from its valley crossings (``level``:
    StepConfig.valley_level) can still move by more than TIME_TOL (``place_end``)."""
    dthr = _level_spread(c, traj, spread, shift, level)
    return 0.5 * sum((_spread_at(spread, 1, x, shift) + dthr) / speed_slope(traj, x) for x in c.valley_t) > TIME_TOL


def _level_spread(c: Contact, traj: SplineTrajectory, spread: Spread, shift: np.ndarray, level: float) -> np.ndarray:
    """K_SIGMA times the spread of the valley's level thr = v_min + level (min(v_a, v_b) - v_min):
    (1 - level) ds(v_min) + level ds(lower peak), ds(v_min) at most the spread at the later
    crossing (the minimum lies before it); the lower peak is the landing swing's unless the
    next one can still come out lower."""
    near = _spread_at(spread, 1, c.valley_t[1], shift)
    v_a, v_b = np.linalg.norm(traj.velocity(np.array([c.swing_peak_t, c.next_swing_t])), axis=1)
    d_a, d_b = _spread_at(spread, 1, c.swing_peak_t, shift), _spread_at(spread, 1, c.next_swing_t, shift)
    lower = np.where(v_b - v_a > d_a + d_b, d_a, np.maximum(d_a, d_b))
    return (1.0 - level) * near + level * lower


def speed_slope(traj: SplineTrajectory, at: float) -> float:
    """|d|v|/dt| at ``at`` (the tangential acceleration; never 0)."""
    return max(abs(float(tangential_acceleration(traj, np.array([at]))[0])), 1e-9)
