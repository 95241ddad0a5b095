"""Live fusion: smooth the last ``window`` seconds every ``hop`` seconds and
release only what has settled.

The windows end on the global grid T_k = k * hop; window k smooths the
observations in [T_k - window, T_k] with knots on the global grid
``k * knot_spacing``, so consecutive windows share their pieces (while a stance
waits to be decided, a window starts at the latest LOOKBACK + REACH_MARGIN before
its landing swing's peak: what its decision reads, ``_pending_reach``).  The spline
near a window's ends is pulled by the missing data beyond them; everything
older than ``T_k - lag`` has settled: more data no longer moves it by more than
the stated tolerance (docs/gait_fusion.md; test_gait_fusion_live.py measures
live against batch), provided every sensor's data up to T_k have arrived.  They
need not have: a detector working off a backlog delivers its legs in batches,
up to 1.7 s of data behind the others in a 5x replay.  So window k is smoothed
only once T_k <= n_slow, the newest stamp of the slowest *active* sensor (the
per-sensor watermark), and from the observations up to T_k only: what a window
releases depends on the data, not on when they arrived (a replay at 5x
releases what 1x releases).  With T the newest observation, a sensor s is
active while T - n_s <= min(sensor_wait, late_s + hop), late_s being how far
behind T its newest observations arrived over the last ``window`` s of data (a
detector's batch lag, learnt from the stream; a sensor on time that stops
seeing the legs is waited for one hop only), and (when the caller gives
receive times) it delivered something within the last ``sensor_silence`` s of
the receive clock.  A sensor expected but not heard from yet counts as seen at
the first observation, ``sensor_wait`` late.  A sensor whose detector reports its
progress (``note_progress``: every leg of it up to a stamp has been published and
added, /<s>/legs/progress) is known to be behind rather than empty-handed: its
newest is its progress (its newest leg is not: the other side's topic may lag it),
and it is waited for up to
``sensor_wait`` s of data whatever its past lateness, or longer while the newest data
of all passed its progress at most ``sensor_silence`` s ago on the receive clock (a
fast replay: 2 s of the clock are 10 s of data at 5x), as long as its last report
is at most ``sensor_silence`` s old (then the rule above applies again).  A dead, unplugged or occluded
sensor therefore holds the release at most min(sensor_wait, rate x
sensor_silence) s of data.  Bound on the release horizon H = T_k - lag:
H >= T - lag - sensor_wait - hop.
Each window releases the samples in (previous horizon, H], so windows
stitch edge to edge, each piece taken from the window in which it lies deepest
inside, ``window - hop - lag`` seconds from the window's start.

Contacts are released when final: a window finds the contacts on its spline up
to ``event_lag`` before its end (a contact between two swing peaks once the
second peak is confirmed there, a closing contact once its rest is seen; for its
placement only, also once the window's cut lies in the second swing's rise past the
first's speed, steps.rising_peak) and places each (``LiveUpdate.placed``: its /gait/steps message) once its time and
place can no longer move by more than half the live = batch tolerance, and
releases it (``LiveUpdate.contacts``, whence the steps) once the values all its
events depend on can no longer, from the spline's own kernel (live.settling: the
posterior spread of the change later data can make, times its measured worst
ratio K_SIGMA); a contact not final yet is found again by a later window, one on
the EVENT_GRID being scheduled for when it will be, and is placed and released
at the latest by the first window that finds it ``event_lag_max`` before its
end.  A window is also scheduled on the EVENT_GRID where its spline shows a
leg's next stance will be found (its next swing peak confirmed), between hop
windows.  A swing cut off where a leg's data really begin or end counts
as a peak (steps.py, open ends): at the start when the leg was unseen for half
a stride before its first observation in the window, at the end when the leg
has been unseen for ``lag``.  A step's gait parameters are released when the next contact of
the opposite foot is known (its line of progression needs it), or with
``flush()`` at the end of a walk.

Latency from an observation to its settled value is at most lag + hop plus the
compute time, plus the slowest active sensor's lag (<= sensor_wait); from a
contact to its placement, the time to the next swing peak's confirmation plus
``event_lag`` and the settling of that peak's speed (the contact time's valley
level depends on it), on EVENT_GRID; at most event_lag_max + hop after the
confirmation.  Both are
reported per update.  The cost of an update does not grow with the length of
the session: observations older than the window and contacts older than the
released steps' context are forgotten.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gait_fusion.core.association import AssociationConfig, associate, settled_before
from gait_fusion.core.combination import LEFT, RIGHT, SIDE_CODES, combine_arrays
from gait_fusion.core.double_support import DoubleSupportHistory, hidden_landing
from gait_fusion.core.events import LOOKBACK
from gait_fusion.core.gait_parameters import BoutNumbers, StepParameters, step_parameters
from gait_fusion.core.spline import SplineSmoother, SplineTrajectory
from gait_fusion.core.steps import (
    MAX_BRIDGE,
    PEAK_AFTER_FO,
    STAND_DECIDED,
    Contact,
    StepConfig,
    detect_contacts,
    speed_grid,
    swing_peaks,
)
from gait_fusion.live.settling import RATE_HZ, ContactSettling, Spread, edge_spread
from leg_detector.shared.frames import Pose2D
from leg_detector.shared.observation import LegObservation

SIDE_OF = {LEFT: "left", RIGHT: "right"}
EVENT_GRID = 0.02
"""s: the grid of the extra windows between the hop windows: one where a leg's next stance
will be found (``LiveFusion._confirmation_due``), one where a found contact's place or
events will be final (``LiveFusion._final_contacts``)"""
ARRIVALS_KEPT = 8192
"""advances of the newest stamp remembered with their receive times (15 Hz x 3 sensors x 2
legs: 30 s), to tell how long ago on the receive clock a lagging detector's progress was due"""
REACH_MARGIN = 0.5
"""s before a pending stance's LOOKBACK at which a window starts at the latest: the spline's
start-edge pull (a window's first ~0.3 s differ from the batch by up to ~13 mm, 1-4 mm
through the next 0.2 s on the walker family)"""
STEP_CONTEXT = 7
"""released contacts kept before the first unreleased one: a step's parameters
need its own foot's previous contact and the opposite foot's two before it
(gait_parameters), which alternating feet put within the last three; the double
support's rules read up to SHARE_REACH (a hidden landing) and STEP_HISTORY + 2 (a
closing step) contacts back, and the first kept one reads as a walk's start, so
they reach one less than this"""


def _fallen(t: np.ndarray, speed: np.ndarray, peak: int, prominence: float) -> float:
    """The first instant after the speed peak at ``peak`` at which the speed has fallen by
    ``prominence`` (where it is confirmed as a swing peak; inf: not in ``t``)."""
    fallen = np.flatnonzero(speed[peak:] <= speed[peak] - prominence)
    return float(t[peak + fallen[0]]) if len(fallen) else np.inf


@dataclass(frozen=True)
class LegSpeed:
    """A leg's speed on the global grid (events.speed_grid) over a window's part of its
    trajectory, evaluated once for the checks that read it from different instants on."""

    t: np.ndarray
    speed: np.ndarray
    lo: float
    """the first instant asked for (the grid starts at its first instant k / rate_hz)"""
    rate_hz: float

    @classmethod
    def of(cls, traj: SplineTrajectory, start: float, end: float, rate_hz: float) -> "LegSpeed":
        """The speed of ``traj`` on the grid over [start, end] within its knots."""
        lo = max(start, traj.t_start)
        t = speed_grid(lo, min(end, traj.t_end), rate_hz)
        return cls(t, np.linalg.norm(traj.velocity(t), axis=1) if len(t) else np.zeros(0), lo, rate_hz)

    def since(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """(times, speeds) from ``t0`` on: the samples speed_grid(max(lo, t0), ...) gives."""
        if not t0 > self.lo:
            return self.t, self.speed
        i = int(np.ceil(t0 * self.rate_hz) - np.ceil(self.lo * self.rate_hz))
        return self.t[i:], self.speed[i:]


@dataclass(frozen=True)
class WindowConfig:
    """Sliding-window settings of the live fusion: window, hop, lag, path rate, extrinsics wait."""
    window: float = 4.5
    """s of data each window smooths: it holds a slow walker's stance (up to ~1.2 s), the
    LOOKBACK before its landing swing and the settling after its next swing peak, so a
    window decides what the batch decides (the walker family's live-only / batch-only
    contacts 7 / 14 at 3 s, 4 / 10 at 4.5 s; latency 1.26 / 1.27 s mean)"""
    hop: float = 0.25
    lag: float = 0.6
    path_rate_hz: float = 50.0
    extrinsics_wait: float = 60.0
    """s of data: while a sensor that sends observations has no extrinsics, the
    release is held back this long (its backlog), then proceeds without it."""
    max_buffer: int = 20000
    """Observations buffered at most (the oldest go first): 60 s of three
    15 Hz sensors' two legs is 5400."""
    sensor_wait: float = 3.0
    """s of data: the release waits for a sensor whose newest observation is at
    most this far behind the newest of all (a detector a batch behind); one
    further behind is not waited for.  0 = release behind the newest of any."""
    sensor_silence: float = 2.5
    """s of the receive clock: a sensor that delivered nothing for this long is
    not waited for (dead, unplugged, or it sees no leg).  Longer than the
    detector's backfill_window (2.0 s) plus a scan: a sensor's first legs of a
    walk come up to that late, and a live run at 1x waits for them as a fast
    replay does (in data time, sensor_wait bounds it there)."""
    event_lag: float = 0.1
    """s: contacts are found on the window's spline up to this far behind its end
    (the swing peak that confirms a stance has fallen by min_prominence there; the
    path: ``lag``), and each is released once its events' values are final
    (live.settling: the spline's edge influence from its own kernel), by the first
    window, on the hop grid or on EVENT_GRID between, that holds them so (0.16-0.2 s
    before ``event_lag_max``).  It relies on every leg of a window being there when
    the window is smoothed, which the detectors' progress reports give
    (``note_progress``); a leg that still comes after its window (a sensor without
    reports, one beyond the waits) can move a released contact: set it to
    ``event_lag_max`` to release every contact 0.35 s behind a window's end."""
    event_lag_max: float = 0.35
    """s: a contact found this far behind a window's end (or ``event_lag``, the larger)
    is released by it even when the bound does not hold it final yet (where the
    spline's kernel is long: sparse or noisy data, shallow accelerations)."""

    def __post_init__(self) -> None:
        reason = self.problem()
        if reason:
            raise ValueError(reason)

    def problem(self) -> str | None:
        """Why these settings are invalid, or None."""
        if not (0.5 <= self.window <= 60.0):
            return f"window must be in [0.5, 60] s, got {self.window}"
        if not (0.01 <= self.hop <= self.window / 2):
            return f"hop must be in [0.01, window/2] s, got {self.hop}"
        if not (0.05 <= self.lag and self.lag + self.hop + 0.5 <= self.window):
            return (f"lag must be >= 0.05 s and lag + hop + 0.5 s <= window (settled samples need data "
                    f"on both sides), got lag={self.lag}, hop={self.hop}, window={self.window}")
        if not (0.05 <= self.event_lag <= self.lag):
            return f"event_lag must be in [0.05, lag] s, got {self.event_lag} (lag {self.lag})"
        if not (0.05 <= self.event_lag_max <= self.lag):
            return f"event_lag_max must be in [0.05, lag] s, got {self.event_lag_max} (lag {self.lag})"
        if not (1.0 <= self.path_rate_hz <= 1000.0):
            return f"path_rate_hz must be in [1, 1000], got {self.path_rate_hz}"
        if not (0.0 <= self.extrinsics_wait <= 600.0):
            return f"extrinsics_wait must be in [0, 600] s, got {self.extrinsics_wait}"
        if not (0.0 <= self.sensor_wait <= 60.0):
            return f"sensor_wait must be in [0, 60] s, got {self.sensor_wait}"
        if not (0.0 <= self.sensor_silence <= 60.0):
            return f"sensor_silence must be in [0, 60] s, got {self.sensor_silence}"
        return None


@dataclass
class LegUpdate:
    """Released samples of one leg's trajectory: times, positions, velocities."""
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray

    def extended(self, t: np.ndarray, traj: SplineTrajectory) -> "LegUpdate":
        """These samples followed by ``traj``'s at ``t`` (the next window's release)."""
        return LegUpdate(np.concatenate([self.t, t]), np.concatenate([self.position, traj.position(t)]),
                         np.concatenate([self.velocity, traj.velocity(t)]))


@dataclass
class LiveUpdate:
    """What one update released."""

    horizon: float
    newest: float
    legs: dict[str, LegUpdate] = field(default_factory=dict)
    contacts: list[Contact] = field(default_factory=list)
    """contacts whose events are all final (FC, FO, place): their steps follow from them"""
    placed: list[Contact] = field(default_factory=list)
    """contacts whose time and place (what /gait/steps carries) are final, each once, at the
    first update that holds them so: at the latest with their release in ``contacts``"""
    steps: list[StepParameters] = field(default_factory=list)
    trajectories: dict[str, SplineTrajectory] = field(default_factory=dict)
    waiting_for_extrinsics: list[str] = field(default_factory=list)
    dropped: int = 0
    relabelled: int = 0
    backlog: int = 0
    """Observations buffered for the sensors waiting for extrinsics."""
    backlog_dropped: int = 0
    """Observations of waiting sensors dropped so far (older than the wait)."""
    watermark: float = np.nan
    """Newest stamp of the slowest active sensor (the release is ``lag`` behind it)."""
    slowest: str = ""
    """That sensor, when it holds the release behind ``newest``."""


class LiveFusion:
    """Pure live core of gait_fusion_node: ``add`` observations, ``update`` every hop."""

    def __init__(self, cfg: WindowConfig = WindowConfig(), smoother: SplineSmoother | None = None,
                 association: AssociationConfig = AssociationConfig(), steps: StepConfig = StepConfig()) -> None:
        self.cfg = cfg
        self.smoother = smoother or SplineSmoother()
        self.association = association
        self.step_cfg = steps
        self.poses: dict[str, Pose2D] = {}
        self._rows: list[tuple[float, float, float, float, float, float, float, int, str, int]] = []
        self.horizon = -np.inf
        self.contacts: list[Contact] = []
        """contacts in time order: those whose step is not released yet, the
        STEP_CONTEXT released before them and those of the last ``window`` s"""
        self._released_t = -np.inf
        """time of the last released step"""
        self._placed: dict[str, deque[Contact]] = {side: deque(maxlen=STEP_CONTEXT) for side in SIDE_OF.values()}
        """per side: the latest placed contacts (``LiveUpdate.placed``)"""
        self.bouts = BoutNumbers()
        """the session's walking bout numbering"""
        self.supports = DoubleSupportHistory()
        """the session's walks' double supports and released landings"""
        self._done: int | None = None
        """k of the last smoothed window on the hop grid, which ended at k * hop"""
        self._last_end = -np.inf
        """end of the last smoothed window (hop grid or EVENT_GRID)"""
        self._scheduled: list[float] = []
        """ends (on EVENT_GRID, sorted) of the extra windows that release a contact once final"""
        self.extra_windows = 0
        """windows smoothed between the hop grid's (on EVENT_GRID) so far"""
        self._first_t = np.inf
        self._reach = np.inf
        """where the next window starts at the latest: LOOKBACK + REACH_MARGIN before the landing
        swing peak of the next stance to decide (``_pending_reach``)"""
        self._kept_from = -np.inf
        """start of the last smoothed window: the observations before it are forgotten"""
        self._newest = -np.inf
        self.after_window: dict[str, int] = {}
        """per sensor: observations that arrived after a window they lie in was
        smoothed (0 = the release is exactly what the data give, independent of
        arrival times).  Measured: a detector's backfilled legs (a new track's
        first legs, up to backfill_window old, which the watermark does not wait
        for); a stream that fell further behind than its bounds would add to it."""
        self.backlog_dropped = 0
        self.sensor_newest: dict[str, float] = {}
        """newest stamp per sensor (data time)"""
        self.sensor_received: dict[str, float] = {}
        """receive time of each sensor's latest observation (caller's clock)"""
        self.expected: frozenset[str] = frozenset()
        """sensors waited for before their first observation (``expect``)"""
        self._first_rx: float | None = None
        self._late: dict[str, deque[tuple[float, float]]] = {}
        """per sensor: (newest of all, how far behind it) when its own newest advanced, over the
        last ``window`` s of data, only the entries that can still be the maximum"""
        self.progress: dict[str, float] = {}
        """per sensor: the stamp up to which its detector has published every leg, all added"""
        self._arrived: deque[tuple[float, float]] = deque(maxlen=ARRIVALS_KEPT)
        """(newest stamp of all, receive time) each time the newest advanced (caller's clock)"""
        self.progress_received: dict[str, float] = {}
        """receive time of each sensor's latest progress report (caller's clock)"""

    def reconfigured(self, cfg: WindowConfig, smoother: SplineSmoother, association: AssociationConfig,
                     steps: StepConfig) -> "LiveFusion":
        """A LiveFusion with new settings that keeps this one's data, poses,
        released horizon and contacts (run-time parameter changes)."""
        new = LiveFusion(cfg, smoother, association, steps)
        new.poses, new._rows, new.horizon = dict(self.poses), self._rows, self.horizon
        new.contacts, new._released_t, new._first_t = self.contacts, self._released_t, self._first_t
        new._placed, new._reach, new._kept_from = self._placed, self._reach, self._kept_from
        new.bouts, new._last_end, new._scheduled = self.bouts, self._last_end, self._scheduled
        new.supports = self.supports
        new.extra_windows = self.extra_windows
        new._newest, new.after_window = self._newest, self.after_window
        if self._done is not None:  # the next window ends after the last one on the new grid
            new._done = math.floor(self._done * self.cfg.hop / cfg.hop + 1e-9)
        new.backlog_dropped = self.backlog_dropped
        new.sensor_newest, new.sensor_received = self.sensor_newest, self.sensor_received
        new.expected, new._first_rx, new._late = self.expected, self._first_rx, self._late
        new.progress, new.progress_received, new._arrived = self.progress, self.progress_received, self._arrived
        return new

    @property
    def buffered(self) -> int:
        """Number of observations in the window buffer."""
        return len(self._rows)

    def expect(self, sensors: Iterable[str]) -> None:
        """Sensors to wait for from the start: one not heard from yet counts as
        seen at the first observation of any sensor (so the first release waits
        for it up to the same bounds, then goes on without it)."""
        self.expected = frozenset(sensors)

    def set_poses(self, poses: Mapping[str, Pose2D]) -> None:
        """New extrinsics apply to every buffered observation from the next update
        on, which smooths the last window again when they release a held backlog."""
        held = {r[8] for r in self._rows} - set(self.poses)
        self.poses = dict(poses)
        if held & set(self.poses) and self._done is not None:
            self._done -= 1

    def add(self, obs: LegObservation, received: float | None = None) -> None:
        """Buffer one observation; ``received``: its receive time on the caller's
        steady clock (enables the ``sensor_silence`` rule)."""
        c, p = np.asarray(obs.centre, dtype=float), np.asarray(obs.covariance, dtype=float)
        self._first_t = min(self._first_t, float(obs.t))
        if obs.t > self._newest and received is not None:
            self._arrived.append((float(obs.t), float(received)))
        self._newest = max(self._newest, float(obs.t))
        if obs.t <= self._last_end:
            self.after_window[obs.sensor] = self.after_window.get(obs.sensor, 0) + 1
        self._note_lateness(obs.sensor, float(obs.t))
        if received is not None:
            self.sensor_received[obs.sensor] = float(received)
            self._first_rx = float(received) if self._first_rx is None else self._first_rx
        self._rows.append((float(obs.t), c[0], c[1], p[0, 0], p[0, 1], p[1, 1], obs.side_confidence,
                           SIDE_CODES[obs.side], obs.sensor, SIDE_CODES[obs.guess or obs.side]))
        if len(self._rows) > self.cfg.max_buffer:
            self._rows = self._rows[-self.cfg.max_buffer:]

    def add_many(self, obs: Iterable[LegObservation], received: float | None = None) -> None:
        """Add every observation of ``obs`` (see ``add``)."""
        for o in obs:
            self.add(o, received)

    def _note_lateness(self, sensor: str, t: float) -> None:
        """When a sensor's own newest stamp advances: how far behind the newest of
        all it arrived (kept for ``window`` s of data)."""
        if t <= self.sensor_newest.get(sensor, -np.inf):
            return   # a backfilled (older) leg: not the stream's lag
        top = max(self.sensor_newest.values(), default=t)
        self.sensor_newest[sensor] = t
        late = self._late.setdefault(sensor, deque())   # decreasing lateness: its head is the maximum
        at, d = max(top, t), max(0.0, top - t)
        while late and late[-1][1] <= d:
            late.pop()
        late.append((at, d))
        while late[0][0] < at - self.cfg.window:
            late.popleft()

    def note_progress(self, sensor: str, stamp: float, received: float | None = None) -> None:
        """The sensor's detector has published every leg up to ``stamp`` (s of data), and
        all of them have been added (the caller checks: gait_fusion_node counts them);
        ``received``: when, on the caller's receive clock."""
        self.progress[sensor] = max(self.progress.get(sensor, -np.inf), float(stamp))
        if received is not None:
            self.progress_received[sensor] = float(received)

    def _behind(self, t: float, now: float | None) -> float:
        """How long ago, on the receive clock, the newest data of all passed ``t`` (inf: unknown)."""
        if now is None:
            return np.inf
        arrived = self._arrived
        k = bisect.bisect_left(arrived, (t, -np.inf))
        return now - arrived[k][1] if k < len(arrived) else 0.0

    def lateness(self, sensor: str) -> float:
        """How far behind the newest of all the sensor's stream arrived lately (s of
        data): ``sensor_wait`` for an expected sensor not heard from yet."""
        late = self._late.get(sensor)
        return late[0][1] if late else self.cfg.sensor_wait

    def watermark(self, now: float | None = None) -> tuple[float, str]:
        """(newest stamp of the slowest active sensor, that sensor or "" when none
        lags the newest observation); active: see the module docstring."""
        newest = self.newest
        mark, slowest = newest, ""
        silence = self.cfg.sensor_silence
        reporting = {s for s in self.progress
                     if now is None or now - self.progress_received.get(s, now) <= silence}
        unheard = {s: self._first_t for s in self.expected - set(self.sensor_newest)}
        for s, n in {**self.sensor_newest, **unheard}.items():
            if s in reporting:
                continue
            rx = self.sensor_received.get(s, self._first_rx)
            silent = now is not None and rx is not None and now - rx > self.cfg.sensor_silence
            wait = min(self.cfg.sensor_wait, self.lateness(s) + self.cfg.hop)
            if n < mark and newest - n <= wait and not silent:
                mark, slowest = n, s
        for s in reporting:
            n = self.progress[s]   # not its newest leg: the other side's topic may lag it
            if n < mark and (newest - n <= self.cfg.sensor_wait or self._behind(n, now) <= silence):
                mark, slowest = n, s
        return mark, slowest

    @property
    def newest(self) -> float:
        """Newest observation time added (s)."""
        return self._newest

    def due(self, now: float | None = None) -> bool:
        """Whether an update would smooth a new window: the watermark passed the
        end of the next window on the hop grid (cheap; the node calls it per
        observation)."""
        if not self._rows:
            return False
        mark = self.watermark(now)[0]
        return len(self._pending_windows(mark)) > 0 or bool(self._scheduled and self._scheduled[0] <= mark)

    def _pending_windows(self, mark: float) -> range:
        """k of the windows not smoothed yet whose data are all in (k * hop <= mark)."""
        first = math.ceil(self._first_t / self.cfg.hop) if self._done is None else self._done + 1
        last = math.floor(mark / self.cfg.hop) if np.isfinite(mark) else first - 1
        return range(first, last + 1)

    def update(self, final: bool = False, now: float | None = None) -> LiveUpdate | None:
        """Smooth every window whose data have all arrived and release what has
        settled (None: no data); ``final`` (end of the data) then also smooths
        a last window ending at the newest observation and releases everything.
        ``now``: the receive clock (as given to ``add``) for the silence rule.

        Windows end on the global hop grid, k * hop (and on EVENT_GRID where a
        contact becomes final between two), and one is smoothed once the slowest
        active sensor's newest stamp (``watermark``) has passed its end, from the
        observations up to its end only.  So what is released
        depends on the data alone, not on when messages arrive or how often
        this is called (a 5x replay releases what 1x does), as long as no
        sensor falls behind by more than its bounds (module docstring).  Each
        window releases up to ``lag`` before its end: at most ``sensor_wait`` +
        ``hop`` + ``lag`` behind the newest observation.

        While a sensor that sends observations has no extrinsics, the release
        stops ``extrinsics_wait`` s behind the window's end and every
        observation since the released horizon is kept; when the extrinsics
        arrive, the next window smooths from the held horizon (with the usual
        ``window - hop - lag`` of context before it) and releases all of it,
        the waiting sensor's backlog included."""
        if not self._rows:
            return None
        mark, slowest = (self._newest, "") if final else self.watermark(now)
        out = LiveUpdate(self.horizon, self._newest, watermark=mark, slowest=slowest)
        pending = self._pending_windows(mark)
        if pending:
            self._done = pending[-1]
        regular = deque(k * self.cfg.hop for k in pending)
        while regular or (self._scheduled and self._scheduled[0] <= mark):
            extra = self._scheduled[0] if self._scheduled and self._scheduled[0] <= mark else np.inf
            if regular and regular[0] <= extra + 1e-9:
                end = regular.popleft()
            else:
                end = extra
                self.extra_windows += 1
            while self._scheduled and self._scheduled[0] <= end + 1e-9:
                self._scheduled.pop(0)
            self._smooth_window(end, final and not regular and end >= self._newest, out)
        if final and self._last_end < self._newest:
            self._smooth_window(self._newest, True, out)
        out.horizon, out.backlog_dropped = self.horizon, self.backlog_dropped
        out.waiting_for_extrinsics = sorted({r[8] for r in self._rows} - set(self.poses))
        out.backlog = sum(1 for r in self._rows if r[8] not in self.poses)
        out.contacts.sort(key=lambda c: c.t)
        out.placed.sort(key=lambda c: c.t)
        out.steps = self._release_steps(final=False)
        return out

    def _smooth_window(self, end: float, final: bool, out: LiveUpdate) -> None:
        """Smooth the observations in [end - window, end] and add what settled to ``out``."""
        cfg = self.cfg
        self._last_end = max(self._last_end, end)
        waiting = sorted({r[8] for r in self._rows if r[0] <= end} - set(self.poses))
        horizon = end if final else end - cfg.lag
        if waiting and not final:
            horizon = min(horizon, max(self.horizon, end - cfg.extrinsics_wait))
        # back to the pending stance's reach, at most a second window and never before the rows kept
        start = min(end - cfg.window, max(self._reach, self._kept_from, end - 2 * cfg.window))
        if np.isfinite(self.horizon):
            start = min(start, self.horizon - (cfg.window - cfg.hop - cfg.lag))
        elif waiting:
            start = min(start, horizon - (cfg.window - cfg.hop - cfg.lag))
        else:  # nothing released yet: all that was held
            start = min(start, min(r[0] for r in self._rows))
        self.backlog_dropped += sum(1 for r in self._rows if r[0] < start and r[8] not in self.poses)
        self._rows = [r for r in self._rows if r[0] >= start]
        self._kept_from = start
        # in (time, sensor, side) order: the arrival order must not change a bit of the result
        rows = sorted((r for r in self._rows if r[0] <= end and r[8] in self.poses), key=lambda r: (r[0], r[8], r[7]))
        if waiting and not final:  # held: the window a normal update would smooth, extrinsics_wait late
            rows = [r for r in rows if r[0] <= horizon + cfg.lag]
        if not final and rows and max(r[0] for r in rows) <= self.horizon:
            # nothing new since the last release (a gap in the data): what this window could
            # release is empty, so it is not smoothed, and the next data start a fresh window
            self.horizon = max(self.horizon, horizon)
            return
        if len(rows) < 4 or (not final and horizon <= max(self.horizon, min(r[0] for r in rows))):
            return
        sensors = tuple(sorted({r[8] for r in rows}))
        a = np.array([r[:8] for r in rows], dtype=float)
        index = {s: i for i, s in enumerate(sensors)}
        cov = np.stack([np.stack([a[:, 3], a[:, 4]], -1), np.stack([a[:, 4], a[:, 5]], -1)], -2)
        fused = combine_arrays(a[:, 0], a[:, 1:3], cov, a[:, 7].astype(np.int8),
                               np.array([index[r[8]] for r in rows], dtype=np.int16), sensors, self.poses,
                               np.array([r[9] for r in rows], dtype=np.int8), a[:, 6])
        kept, report = associate(fused, self.association)
        out.dropped += report.dropped
        out.relabelled += report.relabelled
        first = self.horizon if np.isfinite(self.horizon) else start
        event_horizon = horizon if waiting else horizon + cfg.lag - cfg.event_lag
        found: list[Contact] = []
        data = {}
        for code, name in SIDE_OF.items():
            leg = kept.of_side(code)
            if len(leg) < 4 or leg.t[-1] - leg.t[0] < 2 * self.smoother.knot_spacing:
                continue
            traj = self.smoother.fit(leg.t, leg.centre, leg.covariance)
            out.trajectories[name] = traj
            data[name] = (leg.t, leg.centre, leg.covariance)
            step = 1.0 / self.cfg.path_rate_hz
            t = np.arange(np.floor(first / step) + 1, np.floor(min(horizon, traj.t_end) / step) + 1) * step
            t = t[(t > first) & (t >= traj.t_start)]
            out.legs[name] = out.legs[name].extended(t, traj) if name in out.legs else \
                LegUpdate(t, traj.position(t), traj.velocity(t))
        for name, traj in out.trajectories.items():
            # at the end of the data the trajectory's end is real: contacts up to it, as the batch
            other = out.trajectories.get("left" if name == "right" else "right")
            found += self._new_contacts(traj, name, start, max(horizon, traj.t_end) if final else event_horizon, other,
                                        np.inf if final else self._data_ended_by(end, other),
                                        rising_end=not final and not waiting)
        rising = [c for c in found if c.next_swing_t > event_horizon - 1.0 / self.step_cfg.rate_hz]
        found = [c for c in found if c not in rising] if rising else found
        if not final and not waiting and (found or rising):
            # the association of the observations from `settled` on may change with later data
            settled = min(end, settled_before(report, end, self.association))

            def found_by_lag(side: str) -> set[float]:
                trajs = out.trajectories
                other = trajs.get("left" if side == "right" else "right")
                return {c.t for c in self._new_contacts(trajs[side], side, start, settled - max(cfg.event_lag, cfg.event_lag_max),
                                                        other, self._data_ended_by(end, other))}
            found = self._final_contacts(found, out.trajectories, data, end, found_by_lag, out, settled, rising)
        self.horizon = max(self.horizon, horizon)
        self._place([c for c in found if self._placed_as(c) is None], out)
        found = [self._as_placed(c) for c in found]
        out.contacts += found
        self._note_contacts(found)
        speeds = {name: LegSpeed.of(traj, start, end, self.step_cfg.rate_hz) for name, traj in out.trajectories.items()}
        self._reach = min((self._pending_reach(speed, name) for name, speed in speeds.items()), default=np.inf)
        if not final and not waiting:
            for name, speed in speeds.items():
                self._schedule(self._confirmation_due(speed, name), end)

    def _pending_reach(self, leg: LegSpeed, side: str) -> float:
        """LOOKBACK + REACH_MARGIN before the first swing peak after the leg's last found
        contact (the landing swing of its next stance to decide; inf: none in the window).
        That stance's decision reads the leg's slowest instant up to LOOKBACK before the peak
        and the other leg there (the step-in-place test): a window that starts later holds a
        spline the data before its start no longer determine (a long turn stance is decided
        ~4 s after its landing peak), so the windows reach back to it until it is decided."""
        t, speed = leg.since(max((c.t for c in self.contacts if c.side == side), default=-np.inf))
        if len(t) < 3:
            return np.inf
        peaks = swing_peaks(t, speed, self.step_cfg)
        return float(t[peaks[0]]) - LOOKBACK - REACH_MARGIN if len(peaks) else np.inf

    def _confirmation_due(self, leg: LegSpeed, side: str) -> float:
        """When a window will find the leg's next stance (its next swing peak confirmed
        ``event_lag`` before the window's end), as this window's whole spline shows it: the
        second swing peak after the leg's last placed contact, where its speed has fallen by
        min_prominence; a speed top past which it has not fallen that far yet, plus the time
        the peak before it took from its top to that fall (the spline flattens towards a
        window's end, so its last samples' deceleration predicts the fall late); plus
        ``event_lag``; with neither, when its stance after the last swing peak will be
        decided standing (STAND_DECIDED + PEAK_AFTER_FO after that peak, plus ``event_lag``;
        inf: no swing peak in the window).  It decides only when a window is smoothed: what
        that window finds is decided by its own data."""
        cfg = self.step_cfg
        placed = self._placed[side]
        t, speed = leg.since(placed[-1].t if placed else -np.inf)
        if len(t) < 3:
            return np.inf
        mine = swing_peaks(t, speed, cfg)
        if not len(mine):
            return np.inf
        if len(mine) >= 2:
            return _fallen(t, speed, int(mine[1]), cfg.min_prominence) + self.cfg.event_lag
        last = int(mine[0])
        settle = _fallen(t, speed, last, cfg.min_prominence) - float(t[last])
        valley = last + int(np.argmin(speed[last:]))
        top = valley + int(np.argmax(speed[valley:]))
        if top < len(t) - 1 and speed[top] >= cfg.min_swing_speed and speed[top] - speed[valley] >= cfg.min_prominence:
            return float(t[top]) + settle + self.cfg.event_lag   # past its top, not fallen far enough yet
        return float(t[last]) + STAND_DECIDED + PEAK_AFTER_FO + self.cfg.event_lag   # standing: decided then

    def _schedule(self, ready: float, end: float) -> None:
        """Schedule a window on EVENT_GRID at ``ready`` (or the first grid instant after
        it) when that comes after ``end`` and before the next hop window."""
        at = math.ceil(ready / EVENT_GRID - 1e-9) * EVENT_GRID if np.isfinite(ready) else np.inf
        next_hop = (math.floor(end / self.cfg.hop + 1e-9) + 1) * self.cfg.hop - 1e-9
        if end + 1e-9 < at < next_hop and at not in self._scheduled:
            bisect.insort(self._scheduled, at)

    def _final_contacts(self, found: list[Contact], trajectories: Mapping[str, SplineTrajectory],
                        data: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], end: float,
                        found_by_lag: Callable[[str], set[float]], out: LiveUpdate,
                        settled: float = np.inf, rising: Sequence[Contact] = ()) -> list[Contact]:
        """The contacts of ``found`` whose events are final in the window ending at ``end``
        (live.settling), in time order up to the first that is not: it and the later ones
        are found again by a later window.  Where the association of the window's
        observations from ``settled`` on may still change with the data after its end
        (association.settled_before), they are final only as in a window ending there: the
        bound is read off this window's spread shifted back by ``end - settled`` (the
        spread of a window at its own end's distance), so an event that reads those
        observations is held until a window holds their association final.  Each contact
        whose time and place are final (``ContactSettling.place_end``) is placed in ``out`` at once, even where its events are not;
        a window on EVENT_GRID is scheduled for when a place not final yet will be, when
        that comes before the next hop window (the events, which only the steps wait for,
        with their next opposite contact, are released by the windows that come).  At the
        latest a contact is placed and released by the first window that finds it
        ``event_lag_max`` behind its end, or behind ``settled`` where that is earlier
        (``found_by_lag(side)``: their times, asked only for a contact not final).
        ``rising``: contacts found before their next swing peak is confirmed (the window's
        cut in its rise, steps.rising_peak), placed as the others are once their time and
        place are final, never released: a later window finds them with their events."""
        if not (found or rising):
            return found
        spreads: dict[str, Spread] = {}
        late: dict[str, set[float]] = {}
        longest = self.cfg.window / 2 - self.cfg.hop
        lead = max(0.0, end - settled)
        final_end = end - lead
        released: list[Contact] = []
        blocked = False

        def settling_of(c: Contact) -> ContactSettling:
            traj = trajectories[c.side]
            if c.side not in spreads:
                tau = speed_grid(end - longest, traj.t_end, RATE_HZ)
                spreads[c.side] = (tau - lead, *edge_spread(self.smoother, *data[c.side], tau, (0, 1, 2)))
            return ContactSettling(c, traj, spreads[c.side], longest)
        for c in sorted(found, key=lambda c: c.t):
            def by_lag() -> bool:
                if c.side not in late:
                    late[c.side] = found_by_lag(c.side)
                return c.t in late[c.side]
            settling = settling_of(c)
            if self._placed_as(c) is None:
                placed_at = settling.place_end(final_end, self.step_cfg.valley_level)
                if placed_at <= final_end + 1e-9 or by_lag():
                    self._place([c], out)
                else:
                    self._schedule(placed_at + lead, end)
            if blocked:
                continue
            if settling.release_end(final_end) <= final_end + 1e-9 or by_lag():
                released.append(c)
            else:
                blocked = True
        for c in rising:
            if self._placed_as(c) is None:
                placed_at = settling_of(c).place_end(final_end, self.step_cfg.valley_level)
                if placed_at <= final_end + 1e-9:
                    self._place([c], out)
                else:
                    self._schedule(placed_at + lead, end)
        return released

    def _placed_as(self, c: Contact) -> Contact | None:
        """The placed contact of ``c``'s stance (found by this or an earlier window), or None."""
        gap = self.step_cfg.min_stride_time / 2
        return next((p for p in self._placed[c.side] if abs(c.t - p.t) < gap), None)

    def _as_placed(self, c: Contact) -> Contact:
        """``c`` with the time and place of its /gait/steps message (the same within the
        tolerance it was placed to), so that its step's ``t``, ``x``, ``y`` are the message's."""
        p = self._placed_as(c)
        return c if p is None else replace(c, t=p.t, x=p.x, y=p.y)

    def _place(self, contacts: list[Contact], out: LiveUpdate) -> None:
        for c in contacts:
            out.placed.append(c)
            self._placed[c.side].append(c)

    def flush(self) -> list[StepParameters]:
        """Release the parameters of the steps still waiting (end of a walk)."""
        return self._release_steps(final=True)

    def _data_ended_by(self, end: float, other: SplineTrajectory | None) -> float:
        """The latest last observation of a leg whose data end in the window ending at ``end``:
        ``lag`` before it where the other leg is unseen as long (the person left, or is hidden);
        MAX_BRIDGE before it while the other leg is seen, as the batch bridges such a gap (the
        line layout's far leg hidden behind the near one for up to ~1 s, its foot off inside:
        a window that took its data's end for real released its stance as a closing contact)."""
        seen = other is not None and other.t_end > end - self.cfg.lag
        return end - (MAX_BRIDGE if seen else self.cfg.lag)

    def _new_contacts(self, traj: SplineTrajectory, side: str, start: float, horizon: float,
                      other: SplineTrajectory | None = None, ended: float = np.inf,
                      rising_end: bool = False) -> list[Contact]:
        """The contacts of ``traj`` in [start, horizon] not released yet.  A leg's data start
        is real (not the window's cut) when nothing of it was seen for half a stride before
        it; its end when its last observation is at most ``ended``: ``lag`` before the window's
        end (a leg unseen for only ``event_lag`` is seen again in the next observations: a
        stepping turn's right leg, 0.16 s unseen before a window's end, made the stance
        after its 0.95 m/s turn swing a closing contact the batch, which sees it swing
        again 1.55 s later, has not); inf at the data's end."""
        open_start = traj.t_start - start >= self.step_cfg.min_stride_time / 2 or start < self._first_t
        open_end = traj.t_end <= min(horizon, ended)
        found = detect_contacts(traj, side, self.step_cfg, t_from=start, t_to=horizon,
                                open_start=open_start, open_end=open_end, other=other,
                                rising_end=rising_end and not open_end)
        mine = [c for c in self.contacts if c.side == side]
        last = max((c.t for c in mine), default=-np.inf)
        lifted = max(mine, key=lambda c: c.t).fo_t if mine else np.nan
        gap = self.step_cfg.min_stride_time / 2
        # a contact whose landing swing peaked before the last one of its side is that stance found
        # again (a closing contact released at its rest, found later as the stance of a later swing);
        # one that lands before the foot left the floor of its last stance is that stance again (a
        # window starting in a gap of the standing leg's observations, its data's first instant
        # taken for a landing)
        return [c for c in found if c.t > last + gap and c.t > self.horizon - self.cfg.window / 2
                and not c.swing_peak_t < last and not c.fc_t < lifted]

    def _note_contacts(self, found: list[Contact]) -> None:
        if found:
            self.contacts = sorted(self.contacts + found, key=lambda c: c.t)

    def _release_steps(self, final: bool) -> list[StepParameters]:
        """The steps, in time order, whose parameters are known; then forget the
        contacts no longer needed (so the cost of an update does not grow with
        the length of the session)."""
        params = step_parameters(self.contacts, self.bouts, self.supports)
        pending = [p for p in params if p.t > self._released_t]
        out = pending[:len(pending) if final else self._ready_count(pending, self.contacts)]
        if out:
            self._released_t = out[-1].t
            self.bouts.settle(self._released_t)
            self.supports.settle(self._released_t)
        times = [c.t for c in self.contacts]
        cut = max(0, bisect.bisect_right(times, self._released_t) - STEP_CONTEXT)
        cut = min(cut, bisect.bisect_left(times, self.horizon - self.cfg.window))
        self.contacts = self.contacts[cut:]
        if self.contacts:
            self.bouts.forget_before(self.contacts[0].t)
            self.supports.forget_before(self.contacts[0].t)
        return out

    @staticmethod
    def _ready_count(params: list[StepParameters], contacts: list[Contact]) -> int:
        """Steps in time order up to the first one that is not final yet: one whose opposite foot
        has not landed after it, or whose opposite foot's next landing was hidden
        (``hidden_landing``) while its own foot has not landed again: that landing is placed
        between its own foot's landings (core.double_support), and the foot off of this step
        follows from it."""
        at = {c.t: i for i, c in enumerate(contacts)}
        n = 0
        for p in params:
            i = at.get(p.t)
            later = contacts[i + 1:] if i is not None else []
            other = next((c for c in later if c.side != p.side), None)
            if other is None or (hidden_landing(other) and not any(c.side == p.side for c in later)):
                break
            n += 1
        return n
