"""The calibration in the one order the node and the offline tool share:
captured positions -> eq. 12-13 initialisation (the conventional result) ->
joint GLS (eq. 14-23)."""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from multi_calib.initialisation import DEFAULT_MIN_SPREAD, Initialisation, initialise
from multi_calib.joint_gls import (
    DEFAULT_GAMMA,
    DEFAULT_HUBER,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_RADIUS_TOLERANCE,
    DEFAULT_RADIUS_VAR,
    DEFAULT_RANGE_MODEL,
    CalibrationResult,
    RangeModel,
    solve_extrinsics,
)
from multi_calib.known_length import KnownDistance
from multi_calib.observation import CalibrationError
from multi_calib.position_capture import CapturedPosition


@dataclass(frozen=True)
class SolveSettings:
    """Settings of the joint calibration solve: radius prior, GLS iterations, radius tolerance, minimum spread, ray-normal noise."""
    radius_var: float = DEFAULT_RADIUS_VAR
    gamma: float = DEFAULT_GAMMA
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    radius_tolerance: float = DEFAULT_RADIUS_TOLERANCE
    min_spread: float = DEFAULT_MIN_SPREAD
    ray_normal: bool = True
    """False: eq. 19's normals from the noisy points (biased; for comparisons only)."""
    range_model: RangeModel = DEFAULT_RANGE_MODEL
    """Per-sensor range bias / scale estimated jointly with the poses (joint_gls.RangeModel)."""
    huber: float = DEFAULT_HUBER
    """Huber k of the robust joint GLS (joint_gls.DEFAULT_HUBER); 0 = the paper's GLS."""
    known_distances: tuple[KnownDistance, ...] = ()
    """Measured distances between positions: they fix the range scale common to all sensors
    (multi_calib.known_length)."""


def calibrate(positions: Sequence[CapturedPosition], sensors: Sequence[str], reference: str,
              radius: float, settings: SolveSettings = SolveSettings()
              ) -> tuple[Initialisation, CalibrationResult]:
    """Conventional and joint-GLS calibration from captured positions."""
    if len(positions) < 2:
        raise CalibrationError(f"{len(positions)} cylinder position(s) captured; at least two positions "
                               "seen by each sensor pair are needed (the paper uses five)")
    observations = [o for p in positions for o in p.observations]
    init = initialise(observations, sensors, reference, radius, settings.min_spread)
    def solve(model: RangeModel) -> CalibrationResult:
        return solve_extrinsics(observations, init, sensors, reference, radius, settings.radius_var,
                                settings.gamma, settings.max_iterations, settings.radius_tolerance,
                                ray_normal=settings.ray_normal, model=model, huber=settings.huber,
                                known=settings.known_distances)

    result = solve(settings.range_model)
    unobserved = unobservable_range_terms(result, settings.range_model)
    if unobserved:
        result = dataclasses.replace(result, warnings=result.warnings + [
            f"range {', '.join(unobserved)} not determined by these positions (posterior sd above "
            f"{OBSERVABLE_FRACTION:g} of the prior): held by its prior, which the 1-sigma includes; add "
            "positions at other bearings and ranges from each sensor to estimate it"])
    floor = None if settings.known_distances else common_scale_floor(result, settings.range_model)
    if floor:
        result = dataclasses.replace(result, warnings=result.warnings + [floor])
    return init, result


OBSERVABLE_FRACTION = 0.5
"""A range-model term whose posterior sd exceeds this fraction of its prior sd is not
determined by the data (the prior holds it; line layout: every position seen from one side)."""


def unobservable_range_terms(result: CalibrationResult, model: RangeModel) -> list[str]:
    """'bias of <s>' / 'scale of <s>' for each estimated term the data do not determine.  A scale
    is judged relative to the others: the part common to all sensors is never determined
    (:func:`common_scale_floor`), and its prior share sigma^2 / N is taken out first."""
    out = [f"bias of {s}" for s, sd in result.range_bias_sd.items()
           if sd > OBSERVABLE_FRACTION * model.bias_sigma]
    common = model.scale_sigma ** 2 / max(len(result.range_scale), 1)
    out += [f"scale of {s}" for s, sd in result.range_scale_sd.items()
            if np.sqrt(max(sd * sd - common, 0.0)) > OBSERVABLE_FRACTION * model.scale_sigma]
    return out


def common_scale_floor(result: CalibrationResult, model: RangeModel) -> str | None:
    """The warning that a range scale error common to all sensors is not observable, with what it
    adds to the farthest sensor's position 1-sigma (sigma / sqrt(N) times its distance from the
    reference); None without a scale model."""
    if model.scale_sigma <= 0 or not result.range_scale:
        return None
    sd = model.scale_sigma / np.sqrt(len(result.range_scale))
    far = max(result.poses.values(), key=lambda p: float(np.hypot(p.x, p.y)))
    dist = float(np.hypot(far.x, far.y))
    return (f"a range scale error common to all sensors scales the whole scene and no cylinder position "
            f"shows it: it is taken from the prior (sd {sd * 100:.3f} %), which alone gives "
            f"{sd * dist * 1000:.1f} mm 1-sigma at {dist:.2f} m from the reference; only a known length "
            "(sensors with calibrated range scale, or a measured distance) removes it")


def report_lines(init: Initialisation, result: CalibrationResult) -> list[str]:
    """Human-readable summary: per-sensor pose, 1-sigma, residual RMS, conventional pose."""
    lines = [f"joint GLS: {result.iterations} iterations, {result.n_points} points, "
             f"chi2/dof = {result.chi2 / max(result.dof, 1):.2f}, "
             f"radius error estimate {result.radius_error * 1000:+.2f} mm"]
    for s, pose in result.poses.items():
        sd = result.pose_covariance(s).diagonal() ** 0.5
        conv = init.poses[s]
        lines.append(f"  {s}: x={pose.x:+.4f} y={pose.y:+.4f} m yaw={pose.yaw:+.5f} rad "
                     f"(1-sigma {sd[0] * 1000:.2f} mm, {sd[1] * 1000:.2f} mm, {sd[2] * 180 / 3.141592653589793:.4f} deg) "
                     f"residual RMS {result.residual_rms[s] * 1000:.2f} mm | conventional "
                     f"x={conv.x:+.4f} y={conv.y:+.4f} yaw={conv.yaw:+.5f}")
    for sensor, b in result.range_bias.items():
        lines.append(f"  {sensor}: range bias {b * 1000:+.2f} mm (1-sigma {result.range_bias_sd[sensor] * 1000:.2f} mm)")
    for sensor, k in result.range_scale.items():
        lines.append(f"  {sensor}: range scale error {k * 100:+.3f} % (1-sigma {result.range_scale_sd[sensor] * 100:.3f} %)")
    lines.append("  cylinder centres in the reference frame (m): " + ", ".join(
        f"{k} ({c[0]:+.3f}, {c[1]:+.3f})" for k, c in zip(result.positions, result.centres)))
    lines += [f"  {line}" for line in result.length_report]
    lines += [f"  warning: {w}" for w in result.warnings]
    return lines
