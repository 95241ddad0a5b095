"""What the simulated LiDARs look at: sensors, a walker, a calibration cylinder,
poles, walls, and the paper's two layouts as presets.

World frame: x along the walkway, y to its left, yaw counter-clockwise (REP-103).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lidar_driver.sim.effects import Effects, LegOutline, SensorEffects
from lidar_driver.sim.gait_family import FamilyWalker, Route, family_walker
from lidar_driver.sim.walker import Walker, WalkSpec


@dataclass(frozen=True)
class SensorSpec:
    """One 360° LiDAR at shin height.  ``phase`` (s) shifts its turn starts
    relative to the scenario's t0; noise per the paper §IV-A: range std
    ``range_noise_per_m * d``, bearing std ``angle_noise_deg``."""

    name: str
    x: float
    y: float
    yaw: float
    samples_per_turn: int = 720
    rate_hz: float = 10.0
    phase: float = 0.0
    clockwise: bool = True
    range_min: float = 0.15
    range_max: float = 12.0
    range_noise_per_m: float = 0.001
    angle_noise_deg: float = 0.001
    dropout_prob: float = 0.001
    stamp_jitter_std: float = 0.0002
    angle_start: float = math.pi
    effects: SensorEffects | None = None

    def __post_init__(self) -> None:
        reason = self.problem()
        if reason:
            raise ValueError(f"SensorSpec {self.name!r} rejected: {reason}")

    def problem(self) -> str | None:
        """Why this sensor's settings are invalid, or None."""
        checks = [
            (bool(self.name) and "/" not in self.name and " " not in self.name,
             f"name must be a non-empty topic-safe word, got {self.name!r}"),
            (all(math.isfinite(v) for v in (self.x, self.y, self.yaw, self.phase, self.angle_start)),
             "pose, phase and angle_start must be finite"),
            (16 <= self.samples_per_turn <= 100_000, f"samples_per_turn must be in [16, 1e5], got {self.samples_per_turn}"),
            (0.5 <= self.rate_hz <= 50.0, f"rate_hz must be in [0.5, 50], got {self.rate_hz}"),
            (0.0 <= self.range_min < self.range_max, f"need 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"),
            (self.range_noise_per_m >= 0 and self.angle_noise_deg >= 0, "noise std must be >= 0"),
            (0.0 <= self.dropout_prob < 1.0, f"dropout_prob must be in [0, 1), got {self.dropout_prob}"),
            (0.0 <= self.stamp_jitter_std < 0.1 / self.rate_hz,
             f"stamp_jitter_std must be >= 0 and well below the turn time, got {self.stamp_jitter_std}"),
        ]
        return next((msg for ok, msg in checks if not ok), None)

    @property
    def pose(self) -> list[float]:
        """World pose [x, y, yaw]."""
        return [self.x, self.y, self.yaw]

    @property
    def scan_time(self) -> float:
        """Time of one turn (s)."""
        return 1.0 / self.rate_hz

    @property
    def time_increment(self) -> float:
        """Time between two samples (s)."""
        return self.scan_time / self.samples_per_turn

    @property
    def angle_increment(self) -> float:
        """REP-103 bearing step between consecutive samples: negative when spinning clockwise."""
        step = 2.0 * math.pi / self.samples_per_turn
        return -step if self.clockwise else step

    def bearings(self) -> np.ndarray:
        """Sensor-frame bearing of each sample of a turn, in acquisition order."""
        return self.angle_start + self.angle_increment * np.arange(self.samples_per_turn)


@dataclass(frozen=True)
class Pole:
    """A static vertical pole (circle in the scan plane)."""
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class Wall:
    """A static wall (segment in the scan plane)."""
    x1: float
    y1: float
    x2: float
    y2: float


@dataclass(frozen=True)
class MovingCircle:
    """A circle moving at constant velocity: at time t its centre is (x, y) + (vx, vy)(t - t_ref)."""

    x: float
    y: float
    vx: float
    vy: float
    radius: float
    t_ref: float = 0.0

    def centre(self, t: np.ndarray) -> np.ndarray:
        """Centre at times ``t`` (constant velocity from t_ref)."""
        dt = np.asarray(t, dtype=float) - self.t_ref
        return np.column_stack((self.x + self.vx * dt, self.y + self.vy * dt))


@dataclass(frozen=True)
class Cylinder:
    """A calibration cylinder held still at ``positions`` for ``hold`` s each,
    absent for ``gap`` s while it is carried to the next one (or, with
    ``carried``, in view and moving at constant speed from one position to the
    next, as when the person carrying it stays out of the scan plane).
    ``radius`` is the radius the user measured and configures
    (``cylinder_radius``); the rays hit ``true_radius`` when given (a tape
    error: the paper's r_e, eq. 17)."""

    radius: float
    positions: tuple[tuple[float, float], ...]
    t_start: float
    hold: float = 1.0
    gap: float = 1.5
    true_radius: float | None = None
    carried: bool = False

    def __post_init__(self) -> None:
        if not self.positions:
            raise ValueError("Cylinder rejected: needs at least one position")
        if not (0.0 < self.radius < 1.0 and self.hold > 0 and self.gap >= 0):
            raise ValueError(f"Cylinder rejected: need 0 < radius < 1, hold > 0, gap >= 0 "
                             f"(got {self.radius}, {self.hold}, {self.gap})")
        if self.true_radius is not None and not 0.0 < self.true_radius < 1.0:
            raise ValueError(f"Cylinder rejected: need 0 < true_radius < 1, got {self.true_radius}")

    @property
    def surface_radius(self) -> float:
        """The radius the rays hit."""
        return self.radius if self.true_radius is None else self.true_radius

    def windows(self) -> list[tuple[float, float]]:
        """[t_begin, t_end] of each held position."""
        step = self.hold + self.gap
        return [(self.t_start + k * step, self.t_start + k * step + self.hold) for k in range(len(self.positions))]

    @property
    def t_end(self) -> float:
        """Time (s) at which the cylinder leaves its last position."""
        return self.windows()[-1][1]

    def centre(self, t: np.ndarray) -> np.ndarray:
        """(n, 2) centre at each time, NaN where the cylinder is absent (being
        moved, unless ``carried``)."""
        t = np.asarray(t, dtype=float)
        out = np.full((t.shape[0], 2), np.nan)
        windows = self.windows()
        for (t_b, t_e), p in zip(windows, self.positions):
            out[(t >= t_b) & (t <= t_e)] = p
        if self.carried:
            for (_, t_e), (t_next, _), p, q in zip(windows, windows[1:], self.positions, self.positions[1:]):
                moving = (t > t_e) & (t < t_next)
                f = (t[moving] - t_e) / (t_next - t_e)
                out[moving] = (1.0 - f)[:, None] * np.asarray(p) + f[:, None] * np.asarray(q)
        return out


@dataclass
class Scenario:
    """A simulated session: sensors, a walker or a calibration cylinder, static clutter, noise and timing."""
    sensors: list[SensorSpec]
    reference_sensor: str
    walker: Walker | FamilyWalker | None = None
    cylinder: Cylinder | None = None
    poles: list[Pole] = field(default_factory=list)
    walls: list[Wall] = field(default_factory=list)
    t0: float = 1_700_000_000.0
    duration: float = 10.0
    seed: int = 0
    movers: list[MovingCircle] = field(default_factory=list)
    name: str = "custom"
    leg_outline: LegOutline | None = None

    def __post_init__(self) -> None:
        names = [s.name for s in self.sensors]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"Scenario rejected: sensor names must be unique and non-empty, got {names}")
        if self.reference_sensor not in names:
            raise ValueError(f"Scenario rejected: reference_sensor {self.reference_sensor!r} not in {names}")
        if not (self.duration > 0 and math.isfinite(self.t0)):
            raise ValueError(f"Scenario rejected: need duration > 0 and finite t0, got {self.duration}, {self.t0}")

    def sensor(self, name: str) -> SensorSpec:
        """The sensor called ``name``; KeyError naming the known ones otherwise."""
        for s in self.sensors:
            if s.name == name:
                return s
        raise KeyError(f"no sensor {name!r} in scenario (have {[s.name for s in self.sensors]})")

    @property
    def t_end(self) -> float:
        """Scenario time (s) at which the session ends."""
        return self.t0 + self.duration

    def segments(self) -> np.ndarray:
        """(k, 4) wall segments x1, y1, x2, y2."""
        return np.array([[w.x1, w.y1, w.x2, w.y2] for w in self.walls], dtype=float).reshape(-1, 4)

    def with_effects(self, effects: Effects) -> "Scenario":
        """A copy seen through ``effects``: every sensor's noise levels, its own SensorEffects (bias
        and scale drawn from the scenario's seed and the sensor's index) and the legs' outline."""
        sensors = []
        for i, s in enumerate(self.sensors):
            noise = {k: v for k, v in (("range_noise_per_m", effects.range_noise_per_m),
                                       ("angle_noise_deg", effects.angle_noise_deg)) if v is not None}
            own = effects.sensor_effects(np.random.default_rng([self.seed, i, 14]))
            sensors.append(dataclasses.replace(s, effects=own if own.active else None, **noise))  # type: ignore[arg-type]
        return dataclasses.replace(self, sensors=sensors, leg_outline=effects.outline())

    def leg_headings(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Each leg's heading (rad) at times ``t``: the family walker's, the classic walker's walk direction."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if isinstance(self.walker, FamilyWalker):
            return self.walker.headings(t)
        heading = self.walker.spec.heading if self.walker is not None else 0.0
        return {side: np.full(t.shape, heading) for side in ("left", "right")}

    def circles_at(self, t: np.ndarray, legs: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Centres (n, m, 2) of every circle at each of the n times (NaN = absent) and radii (m,)."""
        t = np.asarray(t, dtype=float)
        centres: list[np.ndarray] = []
        radii: list[float] = []
        if self.walker is not None and legs:
            pos = self.walker.positions(t)
            centres += [pos["left"], pos["right"]]
            radii += [self.walker.spec.leg_radius] * 2
        if self.cylinder is not None:
            centres.append(self.cylinder.centre(t))
            radii.append(self.cylinder.surface_radius)
        for m in self.movers:
            centres.append(m.centre(t))
            radii.append(m.radius)
        for p in self.poles:
            centres.append(np.broadcast_to([p.x, p.y], (t.shape[0], 2)))
            radii.append(p.radius)
        if not centres:
            return np.zeros((t.shape[0], 0, 2)), np.zeros(0)
        return np.stack(centres, axis=1), np.asarray(radii, dtype=float)


# ------------------------------------------------------------------ presets
SPEEDS: dict[str, dict[str, float]] = {
    "slow": {"speed": 0.8, "step_length": 0.55, "stance_fraction": 0.62, "swing_peak_ratio": 2.75},
    "normal": {"speed": 1.2, "step_length": 0.65, "stance_fraction": 0.60, "swing_peak_ratio": 2.75},
    "fast": {"speed": 1.6, "step_length": 0.78, "stance_fraction": 0.58, "swing_peak_ratio": 3.0},
}
LAYOUTS = ("triangle", "line")
KINDS = ("walk", "calib")
CYLINDER_RADIUS = 0.10


def _room(x0: float, y0: float, x1: float, y1: float) -> list[Wall]:
    return [Wall(x0, y0, x1, y0), Wall(x1, y0, x1, y1), Wall(x1, y1, x0, y1), Wall(x0, y1, x0, y0)]


def _triangle_sensors(**kw: object) -> list[SensorSpec]:
    # lidar1 faces the walkway from one side, lidar2/3 watch it from the other side, beyond its ends
    return [SensorSpec("lidar1", 2.4, -1.4, math.pi / 2, phase=0.000, **kw),  # type: ignore[arg-type]
            SensorSpec("lidar2", -0.6, 1.2, -0.6, phase=0.037, **kw),  # type: ignore[arg-type]
            SensorSpec("lidar3", 5.4, 1.2, -2.5, phase=0.071, **kw)]  # type: ignore[arg-type]


def _line_sensors(**kw: object) -> list[SensorSpec]:
    # all on one side (y = -1.0) of the 20 m walk; lidar1 (reference) in the middle, as in the paper
    kw.setdefault("range_max", 6.0)
    return [SensorSpec("lidar1", 10.0, -1.0, math.pi / 2, phase=0.000, **kw),  # type: ignore[arg-type]
            SensorSpec("lidar2", 3.3, -1.0, 1.2, phase=0.043, **kw),  # type: ignore[arg-type]
            SensorSpec("lidar3", 16.7, -1.0, 1.9, phase=0.081, **kw)]  # type: ignore[arg-type]


def gait_for_speed(speed: str | float) -> dict[str, float]:
    """Walk parameters of a named speed, or interpolated (clamped) between the
    named ones for a speed in m/s."""
    if isinstance(speed, str):
        if speed not in SPEEDS:
            raise ValueError(f"unknown speed {speed!r}; choose one of {tuple(SPEEDS)} or give m/s")
        return dict(SPEEDS[speed])
    v = float(speed)
    if not 0.3 <= v <= 2.0:
        raise ValueError(f"walking speed must be in [0.3, 2.0] m/s, got {v}")
    table = sorted(SPEEDS.values(), key=lambda p: p["speed"])
    xs = [p["speed"] for p in table]
    out = {k: float(np.interp(v, xs, [p[k] for p in table])) for k in table[0]}
    out["speed"] = v
    return out


def scene_ranges(scenario: Scenario, sensor_name: str, angles_rad: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Alias of :func:`lidar_driver.sim.raycast.scene_ranges` (the emulator imports it from here)."""
    from lidar_driver.sim.raycast import scene_ranges as cast
    return cast(scenario, sensor_name, angles_rad, times)


ROUTES: dict[str, Route] = {
    "triangle": Route(start=(-0.3, 0.0), heading=0.0, length=5.0),
    "line": Route(start=(0.0, 0.0), heading=0.0, length=20.0),
}
"""Each layout's walkway for the walker family (gait_family): start, heading, length of one pass."""
CLASSIC = "classic"
"""The walker of ``walker.Walker`` (the default)."""


def preset(layout: str, kind: str, speed: str | float = "normal", seed: int = 0, walker: str = CLASSIC,
           walker_seed: int | None = None, walker_options: dict[str, object] | None = None,
           **overrides: object) -> Scenario:
    """The paper's layouts.  ``speed`` is 'slow' | 'normal' | 'fast' or m/s.
    ``walker`` names a member of the walker family (gait_family.MEMBERS) walking the layout's
    ``ROUTES`` entry (its named speeds are gait_family.SPEEDS_MPS), drawn with ``walker_seed``
    (default ``seed``) and given ``walker_options`` (passes, stand, pause, duration);
    'classic' is walker.Walker.
    ``overrides`` may name Scenario fields (duration, t0, ...), WalkSpec fields
    (step_width, n_strides, ...; classic walker only), SensorSpec fields (applied to every sensor,
    e.g. range_noise_per_m) or the calibration Cylinder's true_radius, hold, gap, carried."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {LAYOUTS}")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; choose one of {KINDS}")
    gait = gait_for_speed(speed)
    speed_name = speed if isinstance(speed, str) else f"{float(speed):g}mps"
    scen_fields = {f.name for f in dataclasses.fields(Scenario)}
    walk_fields = {f.name for f in dataclasses.fields(WalkSpec)}
    sensor_fields = {f.name for f in dataclasses.fields(SensorSpec)} - {"name", "x", "y", "yaw", "phase"}
    cylinder_fields = {"true_radius", "hold", "gap", "carried"}
    unknown = set(overrides) - scen_fields - walk_fields - sensor_fields - cylinder_fields
    if unknown:
        raise ValueError(f"unknown preset override(s) {sorted(unknown)}; allowed: Scenario, WalkSpec "
                         f"or SensorSpec field names, or Cylinder {sorted(cylinder_fields)}")
    cyl_kw = {k: v for k, v in overrides.items() if k in cylinder_fields}
    scen_kw = {k: v for k, v in overrides.items() if k in scen_fields}
    walk_kw = {k: v for k, v in overrides.items() if k in walk_fields}
    sensor_kw = {k: v for k, v in overrides.items() if k in sensor_fields}
    t0 = float(scen_kw.pop("t0", 1_700_000_000.0))  # type: ignore[arg-type]

    if layout == "triangle":
        sensors = _triangle_sensors(**sensor_kw)
        walls = _room(-2.5, -3.0, 7.5, 3.0)
        poles = [Pole(6.6, -2.3, 0.05)]
        walk = dict(start=(-0.3, 0.0), heading=0.0, n_strides=4, standing_before=2.0, standing_after=2.0)
        calib: tuple[tuple[float, float], ...] = ((1.0, 0.3), (2.4, -0.4), (3.9, 0.5), (1.8, 0.9), (3.2, -0.7))
    else:
        sensors = _line_sensors(**sensor_kw)
        walls = [Wall(-3.0, -2.2, 23.0, -2.2), Wall(-3.0, 2.6, 23.0, 2.6)]
        poles = [Pole(21.5, 1.5, 0.05)]
        walk = dict(start=(0.0, 0.0), heading=0.0, n_strides=None, distance=20.0,
                    standing_before=1.0, standing_after=1.0)
        # the procedure docs/multi_calib.md recommends (not tuned to the simulator): 5 positions per
        # pair of neighbours, all <= 4.5 m from both, spread along the pair: two 2.4 m from the outer
        # sensor either side of the line joining the pair, one behind that line, one on it 2.3 m from
        # lidar1, one 2 m off it; mirrored for lidar1-lidar3 (bench/calib_placement.py --search 4.6)
        pair = ((5.7, -1.4), (5.7, -0.6), (6.1, -1.8), (7.3, 1.0), (7.7, -1.0))
        calib = pair + tuple((20.0 - x, y) for x, y in pair)

    person: Walker | FamilyWalker | None = None
    cylinder = None
    if kind == "walk" and walker != CLASSIC:
        if walk_kw:
            raise ValueError(f"preset override(s) {sorted(walk_kw)} apply to the classic walker only, "
                             f"not to walker {walker!r}")
        person = family_walker(walker, ROUTES[layout], speed, seed if walker_seed is None else walker_seed, t0,
                               **(walker_options or {}))
        duration = person.duration
        speed_name = f"{walker}_{speed_name}"
    elif kind == "walk":
        walk.update(gait)
        walk["seed"] = seed
        walk.update(walk_kw)
        if "distance" in walk_kw:
            walk["n_strides"] = None
        if "n_strides" in walk_kw:
            walk["distance"] = None
        person = Walker(WalkSpec(**walk), t0)  # type: ignore[arg-type]
        duration = person.duration
    else:
        cylinder = Cylinder(CYLINDER_RADIUS, calib, t_start=t0 + 0.5, **cyl_kw)  # type: ignore[arg-type]
        duration = cylinder.t_end - t0 + 0.5
    scen: dict[str, Any] = dict(sensors=sensors, reference_sensor="lidar1", walker=person, cylinder=cylinder, poles=poles,
                walls=walls, t0=t0, duration=duration, seed=seed,
                name=f"{layout}_{kind}" + (f"_{speed_name}" if kind == "walk" else ""))
    scen.update(scen_kw)
    return Scenario(**scen)
