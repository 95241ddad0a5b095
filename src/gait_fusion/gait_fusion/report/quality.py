"""Data quality of a session for the report: the sensors that saw the legs,
the gaps in each leg's observations, and flags a reader should know about."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gait_fusion.core.steps import MAX_STANCE_GAP

GAPS_LISTED = 5
"""the longest gaps named per leg"""
NO_WALKER = "no walker: no foot contact (no leg pair walked like a person: leg_detector's gait check)"
"""the flag of a recording without a stance (an empty room, furniture only)"""
MOVING_SHARE = 0.5
"""a sensor whose scene moved in at least this share of its scans flags a moving sensor"""
SEVERAL_SHARE = 0.5
"""a sensor whose walker had a second walker in view in at least this share of its scans flags several people"""


def leg_gaps(t: np.ndarray, t0: float, longer_than: float = MAX_STANCE_GAP) -> dict[str, Any]:
    """Gaps longer than ``longer_than`` between successive observation times of one leg:
    their count, total length and the longest (start since the recording's start, length)."""
    t = np.sort(np.asarray(t, dtype=np.float64))
    d = np.diff(t)
    big = np.flatnonzero(d > longer_than)
    longest = big[np.argsort(d[big])[::-1][:GAPS_LISTED]]
    return {"count": int(len(big)), "total_s": float(d[big].sum()),
            "longest": [{"t_rel_s": float(t[i] - t0), "length_s": float(d[i])} for i in sorted(longest)]}


def observation_quality(t: np.ndarray, side: np.ndarray, sensor: np.ndarray, sensors: Sequence[str],
                        side_names: dict[int, str], t0: float) -> dict[str, Any]:
    """Observations per sensor and per leg, and each leg's gaps (fused observations' columns)."""
    sensor = np.asarray(sensor)
    side = np.asarray(side)
    per_sensor = {name: int((sensor == i).sum()) for i, name in enumerate(sensors)}
    out: dict[str, Any] = {"observations_per_sensor": per_sensor,
                           "sensors_used": [s for s, n in per_sensor.items() if n > 0]}
    for code, name in side_names.items():
        out[f"gaps_{name}"] = leg_gaps(np.asarray(t)[side == code], t0)
    return out


def flags(quality: dict[str, Any], expected_sensors: Sequence[str], counts: dict[str, Any]) -> list[str]:
    """Plain-language warnings: no walker, several people, moving sensors, silent sensors, long gaps,
    steps left out."""
    out = []
    if not counts.get("stances"):
        out.append(NO_WALKER)
    several = {s: p for s, p in quality.get("people", {}).items()
               if p["walker_scans"] and p["several_people_scans"] >= SEVERAL_SHARE * p["walker_scans"]}
    if several:
        out.append("several people: a second walker in view in " + ", ".join(
            f"{p['several_people_scans']} of {p['walker_scans']} walker scans ({s})" for s, p in several.items())
            + "; the contacts may mix their legs")
    moving = {s: m for s, m in quality.get("scene", {}).items()
              if m["scans"] and m["moving_scans"] >= MOVING_SHARE * m["scans"]}
    if moving:
        out.append("sensor moving: its ranges change from scan to scan in " + ", ".join(
            f"{m['moving_scans']} of {m['scans']} scans ({s})" for s, m in moving.items())
            + " (a sensor on a moving robot?); the method assumes still sensors: furniture moves in its frame,"
              " and a leg pair is published only after gait_confirm of gait")
    silent = [s for s in expected_sensors if s not in quality.get("sensors_used", expected_sensors)]
    if silent:
        out.append(f"no leg observation from {', '.join(silent)}")
    for key in ("gaps_left", "gaps_right"):
        g = quality.get(key)
        if g and g["count"]:
            out.append(f"{key[5:]} leg unseen {g['count']} times for more than {MAX_STANCE_GAP} s "
                       f"({g['total_s']:.1f} s in all)")
    missing = counts.get("phases_undefined", {})
    if missing:
        out.append("gait phases undefined for " + ", ".join(f"{n} stances ({k})" for k, n in missing.items()))
    return out
