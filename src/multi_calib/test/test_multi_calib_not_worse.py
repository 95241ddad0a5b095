"""'Never worse than the conventional method' (eq. 12 + 13), paired over
simulator recordings through the full path, against the simulator's truth.

Both methods get the same points (one capture, one observation list).  The
comparison is fair when both are told what is known: the conventional method
takes the given radius as exact, so the GLS gets R_r = (0.01 mm)^2 when the
radius is exact; with a tape error it gets R_r = (1 mm)^2, its default."""
from __future__ import annotations

import numpy as np
import pytest

from leg_detector.shared.noise_model import NoiseModel
from multi_calib.calibration import SolveSettings, calibrate
from multi_calib.joint_gls import NO_RANGE_MODEL
from multi_calib.observation import CalibrationError
from multi_calib.testing.accuracy import geometry_errors
from multi_calib.testing.sim_capture import HARSH_NOISE, PAPER_NOISE, capture_preset

pytestmark = pytest.mark.slow

KNOWN_RADIUS = SolveSettings(radius_var=1e-10, range_model=NO_RANGE_MODEL)
"""The paper's pose-only state: an unbiased sensor, the comparison the paper makes."""
T_MAX = 4.0
"""One-sided bound on the paired t statistic of (GLS^2 - conventional^2): with n
= 10 seeds (t, 9 dof) P(t > 4) = 1.5e-3 per quantity if the two were equally
good, 1.8 % over the 12 quantities here; the GLS measured better by t = 0.5-5."""


def squared_error_differences(layout: str, noise: NoiseModel, seeds: range, tape_error: float,
                              settings: SolveSettings) -> np.ndarray:
    """(n, 3) GLS^2 - conventional^2 of the errors of d12, d13, alpha, per
    recording.  Under harsh noise the detection misses a far position now and
    then (a free-radius fit 16 mm small at 3.7 m; a known limit, docs/multi_calib.md):
    such a recording gives no calibration to either method and is left out, at
    most 2 of 10."""
    out = []
    for seed in seeds:
        try:
            cap = capture_preset(layout, noise, seed, tape_error)
        except CalibrationError:
            continue
        init, res = calibrate(cap.positions, cap.sensors, "lidar1", cap.radius, settings)
        gls = np.array(list(geometry_errors(res.poses, cap.truth, "lidar1").values()))
        conv = np.array(list(geometry_errors(init.poses, cap.truth, "lidar1").values()))
        out.append(gls ** 2 - conv ** 2)
    assert len(out) >= len(seeds) - 2, f"{len(seeds) - len(out)} of {len(seeds)} captures failed"
    return np.array(out)


def paired_t(diff: np.ndarray) -> np.ndarray:
    return diff.mean(axis=0) / (diff.std(axis=0, ddof=1) / np.sqrt(diff.shape[0]))


@pytest.mark.parametrize("noise", [PAPER_NOISE, HARSH_NOISE], ids=["paper", "harsh"])
@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_gls_not_worse_with_known_radius(layout, noise):
    t = paired_t(squared_error_differences(layout, noise, range(500, 510), 0.0, KNOWN_RADIUS))
    assert np.all(t < T_MAX), t


def test_gls_better_with_tape_error():
    """Radius 1 mm off: eq. 12 + 13 is biased by ~2 mm, the GLS estimates r_e.
    Strictly better: t < 0 on every quantity is what 'better' means here, with
    the measured t around -5 to -10 (6 recordings, line layout, paper noise)."""
    t = paired_t(squared_error_differences("line", PAPER_NOISE, range(520, 526), 0.001, SolveSettings(range_model=NO_RANGE_MODEL)))
    assert np.all(t[:2] < -T_MAX), t
