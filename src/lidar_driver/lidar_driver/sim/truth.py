"""Ground truth of a simulated scenario, saved as ``truth.json`` beside the recording.

Positions are in the world frame unless ``frame`` says otherwise;
``extrinsics[s] = [x, y, yaw]`` of sensor ``s`` in the reference sensor's frame,
p_ref = R(yaw) p_s + (x, y) (ARCHITECTURE.md).  lidar_driver comes before
leg_detector, so the small rotation maths is done here with numpy.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from lidar_driver.sim.gait_family import FamilyWalker, Footfall, Span
from lidar_driver.sim.scene import Scenario
from lidar_driver.sim.walker import SIDES, Walker

TRUTH_FILE = "truth.json"
FORMAT_VERSION = 1


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def relative_pose(reference: list[float], sensor: list[float]) -> list[float]:
    """[x, y, yaw] of ``sensor`` in ``reference``'s frame, both given in the world."""
    t = _rot(reference[2]).T @ (np.array(sensor[:2]) - np.array(reference[:2]))
    return [float(t[0]), float(t[1]), _wrap(sensor[2] - reference[2])]


def _nan_to_null(value: Any) -> Any:
    """Strict JSON: undefined values (NaN) are written as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_null(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nan_to_null(v) for v in value]
    return value


@dataclass
class GroundTruth:
    """The simulator's ground truth of a session: sensor poses and extrinsics, leg trajectories, contacts, steps, cylinder."""
    reference_sensor: str
    sensors: dict[str, dict[str, Any]]           # name -> {"world": [x, y, yaw], rate_hz, ...}
    extrinsics: dict[str, list[float]]           # name -> [x, y, yaw] in the reference frame
    leg_radius: float | None = None
    cylinder_radius: float | None = None
    t: list[float] = field(default_factory=list)
    left: list[list[float]] = field(default_factory=list)
    right: list[list[float]] = field(default_factory=list)
    left_velocity: list[list[float]] = field(default_factory=list)
    right_velocity: list[list[float]] = field(default_factory=list)
    contacts: list[dict[str, Any]] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    walking_distance: float | None = None
    cylinder: list[dict[str, float]] = field(default_factory=list)   # x, y, t_begin, t_end
    footfalls: list[dict[str, Any]] = field(default_factory=list)    # gait_family.Footfall: FC, FO, footprint
    spans: list[dict[str, Any]] = field(default_factory=list)        # gait_family.Span: walk / turn / stand
    walker: str | None = None                                        # 'classic' or the family member
    bout_distances: list[float] = field(default_factory=list)
    scenario: dict[str, Any] = field(default_factory=dict)
    frame: str = "world"
    version: int = FORMAT_VERSION

    # ------------------------------------------------------------ building
    @classmethod
    def from_scenario(cls, scenario: Scenario, rate_hz: float = 200.0) -> "GroundTruth":
        """The truth of ``scenario``, leg trajectories sampled at ``rate_hz``."""
        world = {s.name: s.pose for s in scenario.sensors}
        ref = world[scenario.reference_sensor]
        sensors = {s.name: {"world": s.pose, "rate_hz": s.rate_hz, "samples_per_turn": s.samples_per_turn,
                            "phase": s.phase, "clockwise": s.clockwise, "range_min": s.range_min,
                            "range_max": s.range_max, "range_noise_per_m": s.range_noise_per_m,
                            "angle_noise_deg": s.angle_noise_deg, "dropout_prob": s.dropout_prob,
                            "stamp_jitter_std": s.stamp_jitter_std,
                            "effects": asdict(s.effects) if s.effects is not None else None}
                   for s in scenario.sensors}
        truth = cls(reference_sensor=scenario.reference_sensor, sensors=sensors,
                    extrinsics={n: relative_pose(ref, p) for n, p in world.items()},
                    scenario={"name": scenario.name, "t0": scenario.t0, "duration": scenario.duration,
                              "seed": scenario.seed,
                              "poles": [asdict(p) for p in scenario.poles],
                              "walls": [asdict(w) for w in scenario.walls],
                              "leg_outline": asdict(scenario.leg_outline) if scenario.leg_outline else None})
        walker = scenario.walker
        if walker is not None:
            t = np.linspace(scenario.t0, scenario.t_end, int(round(scenario.duration * rate_hz)) + 1)
            pos, vel = walker.positions(t), walker.velocities(t)
            truth.leg_radius = walker.spec.leg_radius
            truth.t = t.tolist()
            truth.left, truth.right = pos["left"].tolist(), pos["right"].tolist()
            truth.left_velocity, truth.right_velocity = vel["left"].tolist(), vel["right"].tolist()
            truth.contacts = [asdict(c) for c in walker.contacts()]
            truth.steps = [asdict(s) for s in walker.steps()]
            truth.walking_distance = walker.distance()
            truth.scenario["walk"] = walker.spec_dict()
            falls, spans = walker_events(walker)
            truth.footfalls = [asdict(f) for f in falls]
            truth.spans = [asdict(s) for s in spans]
            truth.walker = walker.spec.name if isinstance(walker, FamilyWalker) else "classic"
            truth.bout_distances = (walker.bout_distances() if isinstance(walker, FamilyWalker)
                                    else [walker.distance()])
        cyl = scenario.cylinder
        if cyl is not None:
            truth.cylinder_radius = cyl.radius
            truth.cylinder = [{"x": p[0], "y": p[1], "t_begin": w[0], "t_end": w[1]}
                              for p, w in zip(cyl.positions, cyl.windows())]
        return truth

    # ------------------------------------------------------------- file I/O
    def save(self, path: str | Path) -> Path:
        """Write JSON; ``path`` may be the recording directory (-> truth.json in it)."""
        path = Path(path)
        if path.is_dir():
            path = path / TRUTH_FILE
        payload = _nan_to_null(asdict(self))
        path.write_text(json.dumps(payload, allow_nan=False, separators=(",", ":")))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "GroundTruth":
        """Truth from its JSON file (or the recording directory holding it)."""
        path = Path(path)
        if path.is_dir():
            path = path / TRUTH_FILE
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"no ground truth at {path}") from exc
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path} is not valid truth JSON: {exc}") from exc
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"{path}: truth format version {data.get('version')!r}, expected {FORMAT_VERSION}")
        known = set(cls.__dataclass_fields__)
        truth = cls(**{k: v for k, v in data.items() if k in known})
        truth.steps = [{k: (math.nan if v is None else v) for k, v in s.items()} for s in truth.steps]
        truth.footfalls = [{k: (math.nan if v is None else v) for k, v in f.items()} for f in truth.footfalls]
        return truth

    # ------------------------------------------------------------ accessors
    @property
    def sensor_names(self) -> list[str]:
        """Names of the sensors."""
        return list(self.sensors)

    def sensor_world_pose(self, name: str) -> list[float]:
        """World pose [x, y, yaw] of sensor ``name``."""
        return list(self.sensors[name]["world"])

    def times(self) -> np.ndarray:
        """Sample times (s) of the leg trajectories."""
        return np.asarray(self.t, dtype=float)

    def trajectory(self, side: str) -> np.ndarray:
        """(n, 2) finely sampled shin centre of ``side`` at ``times()``."""
        if side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return np.asarray(getattr(self, side), dtype=float).reshape(-1, 2)

    def velocity(self, side: str) -> np.ndarray:
        """Shin-centre velocities (n, 2) of leg ``side`` at the sample times."""
        return np.asarray(getattr(self, f"{side}_velocity"), dtype=float).reshape(-1, 2)

    def leg_position(self, side: str, t: ArrayLike) -> np.ndarray:
        """Shin centre at arbitrary times (cubic Hermite on the stored samples and velocities)."""
        ts, p, v = self.times(), self.trajectory(side), self.velocity(side)
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), ts[0], ts[-1])
        i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
        h = (ts[i + 1] - ts[i])[:, None]
        s = (t - ts[i])[:, None] / h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * p[i] + h10 * h * v[i] + h01 * p[i + 1] + h11 * h * v[i + 1]

    def contacts_of(self, side: str) -> list[dict[str, Any]]:
        """The foot contacts of ``side``."""
        return [c for c in self.contacts if c["side"] == side]

    def steps_of(self, side: str) -> list[dict[str, Any]]:
        """The steps of ``side``."""
        return [s for s in self.steps if s["side"] == side]

    def cylinder_centres(self) -> np.ndarray:
        """World centres (k, 2) of the calibration cylinder's positions."""
        return np.array([[c["x"], c["y"]] for c in self.cylinder], dtype=float).reshape(-1, 2)

    # --------------------------------------------------------------- frames
    def to_reference(self, points_world: np.ndarray) -> np.ndarray:
        """Map (..., 2) world points into the reference sensor's frame."""
        if self.frame != "world":
            raise ValueError(f"truth is already in frame {self.frame!r}")
        x, y, yaw = self.sensor_world_pose(self.reference_sensor)
        return (np.asarray(points_world, dtype=float) - [x, y]) @ _rot(yaw)

    def vectors_to_reference(self, vectors_world: np.ndarray) -> np.ndarray:
        """World vectors (n, 2) rotated into the reference sensor's frame."""
        yaw = self.sensor_world_pose(self.reference_sensor)[2]
        return np.asarray(vectors_world, dtype=float) @ _rot(yaw)

    def sensor_to_world(self, name: str, points_sensor: np.ndarray) -> np.ndarray:
        """Points (n, 2) in sensor ``name``'s frame, in the world frame."""
        x, y, yaw = self.sensor_world_pose(name)
        return np.asarray(points_sensor, dtype=float) @ _rot(yaw).T + [x, y]

    def truth_in_reference(self) -> "GroundTruth":
        """A copy with trajectories, velocities, contacts, steps and cylinder
        positions in the reference sensor's frame (lengths and times unchanged)."""
        ref = self.to_reference

        def moved(items: list[dict[str, Any]]) -> list[dict[str, Any]]:
            out = []
            for item in items:
                x, y = ref(np.array([item["x"], item["y"]]))
                out.append({**item, "x": float(x), "y": float(y)})
            return out

        def moved_falls(items: list[dict[str, Any]]) -> list[dict[str, Any]]:
            out = []
            yaw = self.sensor_world_pose(self.reference_sensor)[2]
            for item in items:
                (fx, fy), (sx, sy) = ref(np.array([[item["foot_x"], item["foot_y"]], [item["shin_x"], item["shin_y"]]]))
                out.append({**item, "foot_x": float(fx), "foot_y": float(fy), "shin_x": float(sx),
                            "shin_y": float(sy), "heading": _wrap(item["heading"] - yaw)})
            return out

        def traj(values: list[list[float]], fn: Any) -> list[list[float]]:
            return fn(np.asarray(values, dtype=float).reshape(-1, 2)).tolist() if values else []

        return replace(self, left=traj(self.left, ref), right=traj(self.right, ref),
                       left_velocity=traj(self.left_velocity, self.vectors_to_reference),
                       right_velocity=traj(self.right_velocity, self.vectors_to_reference),
                       contacts=moved(self.contacts), steps=moved(self.steps), cylinder=moved(self.cylinder),
                       footfalls=moved_falls(self.footfalls),
                       frame=self.reference_sensor)


def walker_events(walker: Walker | FamilyWalker) -> tuple[list[Footfall], list[Span]]:
    """Footfalls and time spans of any walker.  The classic walker has no foot: its footprint is NaN,
    FC and FO are its heel-strike and toe-off knots, and its contact stands in for the minimum-speed time."""
    if isinstance(walker, FamilyWalker):
        return walker.footfalls(), walker.spans()
    t_go = walker.t0 + walker.spec.standing_before
    t_stop = walker.t_end - walker.spec.standing_after
    falls = []
    for st in walker.stances():
        walking = st.t_on > t_go - 1e-12
        falls.append(Footfall(st.side, st.t_on if walking else math.nan,
                              st.t_off if st.t_off < walker.t_end - 1e-9 else math.nan, math.nan, math.nan,
                              st.contact.x, st.contact.y, walker.spec.heading, 0 if walking else -1, 0, st.contact.t))
    spans = [Span(walker.t0, t_go, "stand"), Span(t_go, t_stop, "walk", 0), Span(t_stop, walker.t_end, "stand")]
    return falls, [s for s in spans if s.t_end > s.t_begin]


def visible_shins(scen: Scenario, scan: Any, min_hits: int = 3) -> np.ndarray:
    """(2,) bool: whether the left / right shin is the first thing hit by at least ``min_hits``
    of ``scan``'s rays within its range limits (the noise-free ray cast of ``scen``): rays
    whose first hit lies on that shin's outline (within the disc that holds it: the leg
    radius, or an effects outline's largest extent)."""
    from lidar_driver.sim.raycast import scene_ranges

    walker = scen.walker
    if walker is None:
        return np.zeros(2, dtype=bool)
    sensor = scen.sensor(scan.frame_id)
    bearings = sensor.bearings()
    times = scan.stamp + scan.time_increment * np.arange(scan.size)
    full = scene_ranges(scen, scan.frame_id, bearings, times)
    world = sensor.yaw + bearings
    dirs = np.column_stack((np.cos(world), np.sin(world)))
    pos = walker.positions(times)
    ok = (full >= scan.range_min) & (full <= scan.range_max)
    with np.errstate(invalid="ignore"):                  # inf * 0 where the ray misses everything
        hits = np.array([sensor.x, sensor.y]) + dirs * np.where(ok, full, np.nan)[:, None]
    radius = walker.spec.leg_radius
    reach = (radius if scen.leg_outline is None else scen.leg_outline.reach(radius)) + 1e-6
    out = np.zeros(2, dtype=bool)
    for j, side in enumerate(SIDES):
        with np.errstate(invalid="ignore"):
            on = np.hypot(*(hits - pos[side]).T) <= reach
        out[j] = int(np.count_nonzero(on)) >= min_hits
    return out

