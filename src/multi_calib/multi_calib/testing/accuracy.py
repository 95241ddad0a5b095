"""How a calibration is judged against truth: the paper's Table 4 quantities
(d12, d13 and the angle alpha at the reference, Fig. 6) and per-sensor pose errors."""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from leg_detector.shared.frames import Pose2D, wrap_angle


def relative_geometry(poses: Mapping[str, Pose2D], reference: str, others: Sequence[str]
                      ) -> dict[str, float]:
    """d_{ref,s} for every other sensor (m) and, for the first two, the angle
    alpha between the lines from the reference to them (rad)."""
    origin = poses[reference].translation
    vec = {s: poses[s].translation - origin for s in others}
    out = {f"d_{reference}_{s}": float(np.hypot(*vec[s])) for s in others}
    if len(others) >= 2:
        a, b = vec[others[0]], vec[others[1]]
        out["alpha"] = abs(float(wrap_angle(float(np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])))))
    return out


def pose_errors(estimate: Mapping[str, Pose2D], truth: Mapping[str, Pose2D]) -> dict[str, np.ndarray]:
    """(x, y, yaw) error of every sensor, estimate - truth (m, m, rad)."""
    out = {}
    for s, t in truth.items():
        e = estimate[s]
        out[s] = np.array([e.x - t.x, e.y - t.y, wrap_angle(e.yaw - t.yaw)])
    return out


def geometry_errors(estimate: Mapping[str, Pose2D], truth: Mapping[str, Pose2D], reference: str
                    ) -> dict[str, float]:
    """Estimated minus true :func:`relative_geometry` (reference-to-sensor distances, the angle between the first two)."""
    others = [s for s in truth if s != reference]
    est, tru = relative_geometry(estimate, reference, others), relative_geometry(truth, reference, others)
    return {k: est[k] - tru[k] for k in tru}
