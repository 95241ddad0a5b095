"""The report's figures (matplotlib, Agg): the walk in the room and the speed
and gait phases against time, each as PNG (inlined in report.html as base64
and written beside it)."""
from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gait_fusion.report.tables import Session

COLOURS = {"left": "#1f5fbf", "right": "#c0392b"}
TRUTH = "#222222"
MAX_PLOT_POINTS = 4000
"""trajectory samples drawn per side (evenly decimated): the figure stays light for a long session"""
DPI = 110
SENSOR_RANGE = 1.0
"""m: length of the heading ray drawn for each sensor"""


@dataclass
class TruthOverlay:
    """Reference values drawn over the measurement (simulator truth, in the reference frame)."""

    contacts: list[dict[str, Any]]
    """side, t (data time) and x, y of each true contact; optional foot_off_t, foot_x, foot_y"""
    legs: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """side -> (t, (n, 2) shin centre)"""


@dataclass
class ReportData:
    """Everything the report draws."""

    session: Session
    legs: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """side -> (t data time, (n, 2) smoothed shin centre)"""
    sensors: dict[str, Sequence[float]] = field(default_factory=dict)
    """sensor -> (x, y, yaw) in the reference frame"""
    sensor_fov: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    """sensor -> (angle_min, angle_max, range_max) of its scans (rad, rad, m), when known"""
    walkway: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    frame: str = "reference"
    truth: TruthOverlay | None = None
    title: str = "gait report"


def _decimated(t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, int(math.ceil(len(t) / MAX_PLOT_POINTS)))
    return t[::step], xy[::step]


def speed_of(t: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """|d xy / dt| by central differences (m/s)."""
    if len(t) < 3:
        return np.full(len(t), np.nan)
    return np.linalg.norm(np.gradient(xy, t, axis=0), axis=1)


def footprints(s: Session) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) footprint of each contact (foot_x/y, else the contact point) and its side."""
    tb = s.table
    fx, fy = tb["foot_x"], tb["foot_y"]
    ok = np.isfinite(fx) & np.isfinite(fy)
    return np.column_stack([np.where(ok, fx, tb["x"]), np.where(ok, fy, tb["y"])]), tb.side


def label_offsets(points: np.ndarray, sides: np.ndarray, distance: float = 9.0) -> np.ndarray:
    """Offsets (points) of each footprint's number: across the walk, the left foot's to the walker's left,
    the right foot's to the right (the progression from the previous to the next footprint), so the
    passes' numbers of the two feet do not overlap; straight up where the progression is unknown."""
    n = len(points)
    out = np.tile([0.0, distance], (n, 1))
    if n < 2:
        return out
    ahead = np.vstack([points[1:], points[-1:]]) - np.vstack([points[:1], points[:-1]])
    norm = np.linalg.norm(ahead, axis=1)
    ok = np.isfinite(norm) & (norm > 1e-6)
    left_normal = np.column_stack([-ahead[:, 1], ahead[:, 0]])
    sign = np.where(sides == "left", 1.0, -1.0)
    out[ok] = distance * sign[ok, None] * left_normal[ok] / norm[ok, None]
    return out


def walk_bounds(data: ReportData, margin: float = 0.5) -> tuple[float, float, float, float]:
    """x0, x1, y0, y1 around the footprints, trajectories, walkway and sensors."""
    pts = [footprints(data.session)[0]]
    pts += [xy for _, xy in data.legs.values()]
    if len(data.walkway):
        pts.append(data.walkway)
    if data.sensors:
        pts.append(np.array([p[:2] for p in data.sensors.values()], dtype=float))
    allp = np.concatenate([p.reshape(-1, 2) for p in pts]) if pts else np.zeros((0, 2))
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if not len(allp):
        return -1.0, 1.0, -1.0, 1.0
    (x0, y0), (x1, y1) = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return float(x0), float(x1), float(y0), float(y1)


def _png(fig: Any, png: Path | None) -> bytes:
    """The figure as PNG bytes (written to ``png`` too): a page with it inline loads in the same time
    whatever the session's length (an SVG of a 10-minute session's footprints and labels does not)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    image = buf.getvalue()
    if png is not None:
        png.write_bytes(image)
    return image


def walk_figure(data: ReportData, png: Path | None = None) -> bytes:
    """The walk in the room: sensors and their fields of view, walkway, the
    shin trajectories, both feet's footprints numbered, the truth over them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Wedge

    x0, x1, y0, y1 = walk_bounds(data)
    w, h = x1 - x0, y1 - y0
    scale = 9.0 / max(w, h)
    fig, ax = plt.subplots(figsize=(max(4.0, w * scale + 1.5), max(4.0, h * scale + 1.0)))
    if len(data.walkway) >= 3:
        ax.add_patch(Polygon(data.walkway, closed=True, fc="#f3efe0", ec="#b8a878", lw=1, label="walkway", zorder=0))
    for name, pose in data.sensors.items():
        x, y, yaw = (float(v) for v in pose[:3])
        lo, hi, rng = data.sensor_fov.get(name, (-math.pi, math.pi, 2 * max(w, h)))
        ax.add_patch(Wedge((x, y), rng, math.degrees(yaw + lo), math.degrees(yaw + hi), fc="#7f8c8d", alpha=0.06,
                           ec="none", zorder=0))
        ax.plot([x], [y], marker=(3, 0, math.degrees(yaw) - 90), ms=13, color="#34495e", zorder=5)
        ax.plot([x, x + SENSOR_RANGE * math.cos(yaw)], [y, y + SENSOR_RANGE * math.sin(yaw)], color="#34495e", lw=1)
        ax.annotate(name, (x, y), xytext=(6, -12), textcoords="offset points", fontsize=8, color="#34495e")
    if data.truth is not None:
        for side, (_, xy) in data.truth.legs.items():
            _, xy = _decimated(np.arange(len(xy)), xy)
            ax.plot(xy[:, 0], xy[:, 1], "-", color=TRUTH, lw=0.5, alpha=0.5,
                    label="true shin path" if side == "left" else None)
    for side, (t, xy) in data.legs.items():
        _, xy = _decimated(t, xy)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=COLOURS[side], lw=0.7, alpha=0.45, label=f"{side} shin (smoothed)")
    fp, sides = footprints(data.session)
    turn = data.session.table.turn
    for side in ("left", "right"):
        sel = sides == side
        ax.plot(fp[sel & ~turn, 0], fp[sel & ~turn, 1], "o", ms=7, mfc=COLOURS[side], mec="white",
                label=f"{side} footprints", zorder=6)
        if (sel & turn).any():
            ax.plot(fp[sel & turn, 0], fp[sel & turn, 1], "o", ms=7, mfc="none", mec=COLOURS[side],
                    label=f"{side} turn steps", zorder=6)
    for i, ((x, y), (ox, oy)) in enumerate(zip(fp, label_offsets(fp, sides))):
        ax.annotate(str(i + 1), (x, y), xytext=(ox, oy), textcoords="offset points", ha="center", va="center",
                    fontsize=6.5, color=COLOURS[sides[i]], zorder=7)
    if data.truth is not None and data.truth.contacts:
        tc = np.array([[c.get("foot_x", c["x"]), c.get("foot_y", c["y"])] for c in data.truth.contacts], dtype=float)
        ax.plot(tc[:, 0], tc[:, 1], "x", color=TRUTH, ms=6, mew=1.2, label="true contacts", zorder=8)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_xlabel(f"x (m, frame {data.frame})")
    ax.set_ylabel("y (m)")
    ax.set_title("the walk in the room: sensors, walkway, footprints numbered in time order")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    image = _png(fig, png)
    plt.close(fig)
    return image


def timeline_figure(data: ReportData, png: Path | None = None, zoom: float = 8.0) -> bytes:
    """Speed of both shins against time with the contacts (FC) and foot offs
    (FO), the stance phases of both feet as bars (double support shaded), the
    whole session and the first ``zoom`` s of the first walking bout."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = data.session
    tb, t0 = s.table, s.t0
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), gridspec_kw={"height_ratios": [2.2, 1.0, 1.6]})
    speed_ax, bars_ax, zoom_ax = axes
    first = next((b for b in s.statistics["bouts"] if b["turn_steps"] < b["stances"]), None)
    z0 = first["t_start_rel_s"] - 0.5 if first else 0.0
    for side, (t, xy) in data.legs.items():
        td, xyd = _decimated(t, xy)
        v = speed_of(td, xyd)
        speed_ax.plot(td - t0, v, color=COLOURS[side], lw=0.8, label=f"{side} shin speed")
        full = speed_of(t, xy)
        sel = (t - t0 >= z0) & (t - t0 <= z0 + zoom)
        zoom_ax.plot(t[sel] - t0, full[sel], color=COLOURS[side], lw=1.0)
    for b in s.statistics["bouts"]:
        colour = "#f6e7c1" if b["turn_steps"] == b["stances"] else "#e8f1e4"
        speed_ax.axvspan(b["t_start_rel_s"], b["t_end_rel_s"], color=colour, zorder=0)
    for a, b in zip(tb["foot_contact_t"][tb.turn] - t0, tb["foot_off_t"][tb.turn] - t0):
        speed_ax.axvspan(a, b if math.isfinite(b) and b > a else a + 0.3, color="#f6e7c1", zorder=0)
    fc, fo = tb["foot_contact_t"] - t0, tb["foot_off_t"] - t0
    lanes = {"left": -0.35, "right": -0.75}
    for k, side in enumerate(("left", "right")):
        sel = tb.side == side
        y = 1 - k
        spans = [(a, b - a) for a, b in zip(fc[sel], fo[sel]) if math.isfinite(b) and b >= a]
        bars_ax.broken_barh(spans, (y - 0.35, 0.7), color=COLOURS[side], alpha=0.8)
        missing = fc[sel][~np.isfinite(fo[sel])]
        bars_ax.plot(missing, np.full(len(missing), y), "|", color=COLOURS[side], ms=14)
        lane = lanes[side]
        zoom_ax.broken_barh(spans, (lane - 0.12, 0.24), color=COLOURS[side], alpha=0.45)
        zoom_ax.plot(fc[sel], np.full(sel.sum(), lane), "v", color=COLOURS[side], ms=7, label=f"{side} FC")
        zoom_ax.plot(fo[sel], np.full(sel.sum(), lane), "^", color=COLOURS[side], ms=7, mfc="white",
                     label=f"{side} FO")
    both = [(a, b) for side in ("left", "right") for a, b in zip(fc[tb.side == side], fo[tb.side == side])
            if math.isfinite(b)]
    ds = _double_support(both)
    bars_ax.broken_barh([(a, b - a) for a, b in ds], (-0.5, 2.0), color="#444444", alpha=0.15)
    if data.truth is not None and data.truth.contacts:
        tfc = np.array([c.get("foot_contact_t", c["t"]) for c in data.truth.contacts], dtype=float) - t0
        tlane = np.array([lanes.get(c["side"], 0.0) for c in data.truth.contacts])
        speed_ax.plot(tfc, np.zeros(len(tfc)), "x", color=TRUTH, ms=6, label="true contacts")
        zoom_ax.plot(tfc, tlane + 0.2, "x", color=TRUTH, ms=7, label="true FC")
        tfo = np.array([c.get("foot_off_t", math.nan) for c in data.truth.contacts], dtype=float) - t0
        if np.isfinite(tfo).any():
            zoom_ax.plot(tfo, tlane + 0.2, "+", color=TRUTH, ms=8, label="true FO")
    speed_ax.set_ylabel("speed (m/s)")
    speed_ax.set_title("shin speed; green = walking bouts, yellow = turns")
    if speed_ax.get_legend_handles_labels()[0]:
        speed_ax.legend(loc="upper right", fontsize=8)
    bars_ax.set_yticks([0, 1], ["right", "left"])
    bars_ax.set_title("stance of each foot (bars), double support (grey), | = no foot off")
    bars_ax.set_xlim(speed_ax.get_xlim())
    zoom_ax.set_xlim(z0, z0 + zoom)
    zoom_ax.set_xlabel("time since the recording's start (s)")
    zoom_ax.set_ylabel("speed (m/s)")
    zoom_ax.set_title(f"first {zoom:g} s of the first walking bout: speed, stance bars, contacts (FC) "
                      "and foot offs (FO)")
    zoom_ax.set_yticks([lanes["right"], lanes["left"], 0, 1, 2, 3], ["right", "left", "0", "1", "2", "3"])
    zoom_ax.legend(loc="upper right", fontsize=7, ncol=3)
    fig.tight_layout()
    image = _png(fig, png)
    plt.close(fig)
    return image


def _double_support(stances: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Intervals covered by two stances at once."""
    events = sorted([(a, 1) for a, _ in stances] + [(b, -1) for _, b in stances])
    out, depth, start = [], 0, 0.0
    for t, d in events:
        if depth == 1 and d == 1:
            start = t
        if depth == 2 and d == -1:
            out.append((start, t))
        depth += d
    return out


def figure_names() -> Mapping[str, str]:
    """The PNG files written beside report.html."""
    return {"walk": "walk.png", "timeline": "timeline.png"}
