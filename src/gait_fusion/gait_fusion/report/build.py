"""One call writes a session's whole report, live and offline alike: the
tables (steps.csv, strides.csv, bouts.csv), summary.json, report.html and its
figures (walk.png, timeline.png), with the truth drawn over them and the
agreement with it when a truth.json is beside the recording."""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gait_fusion.report.figures import ReportData, TruthOverlay
from gait_fusion.report.html import render
from gait_fusion.report.quality import flags
from gait_fusion.report.tables import Session, session, summary_document, write_tables
from gait_fusion.report.validation import compare, footfall_records, matched_counts, truth_records


@dataclass
class Truth:
    """The simulator's truth in the reference frame, as the report uses it."""

    overlay: TruthOverlay
    session: Session


def recording_start(recording: Path, sensors: Sequence[str]) -> float | None:
    """Stamp of the recording's first scan of ``sensors`` (the origin of t_rel_s), None without one."""
    from lidar_driver.recording.reader import read_scans

    return next((scan.stamp for _, scan in read_scans(recording, [f"/{s}/scan" for s in sensors])), None)


def load_truth(recording: Path, t0: float | None = None) -> Truth | None:
    """The truth.json beside (or in) a recording, mapped into the reference frame; None without one."""
    from lidar_driver.sim.truth import TRUTH_FILE, GroundTruth

    folder = recording if recording.is_dir() else recording.parent
    if not (folder / TRUTH_FILE).is_file():
        return None
    truth = GroundTruth.load(folder).truth_in_reference()
    legs = {side: (truth.times(), truth.trajectory(side)) for side in ("left", "right") if getattr(truth, side)}
    falls = getattr(truth, "footfalls", None)
    if falls:
        recs = footfall_records(falls, truth.steps)
        shown = [{"side": r["side"], "t": r["t"], "x": r["foot_x"], "y": r["foot_y"], "foot_contact_t": r["t"],
                  "foot_off_t": r["foot_off_t"]} for r in recs]
    else:
        recs = truth_records(truth.contacts, truth.steps)
        shown = list(truth.contacts)
    return Truth(TruthOverlay(shown, legs), session(recs, t0))


def write_report(out: Path, records: Iterable[Any], *, t0: float | None = None,
                 legs: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                 sensors: Mapping[str, Sequence[float]] | None = None, walkway: np.ndarray | None = None,
                 frame: str = "reference", truth: Truth | None = None, input_path: Path | None = None,
                 parameters: Mapping[str, Any] | None = None, extrinsics: Mapping[str, Sequence[float]] | None = None,
                 sensor_noise: Mapping[str, Any] | None = None, quality: Mapping[str, Any] | None = None,
                 extra: Mapping[str, Any] | None = None, expected_sensors: Sequence[str] = (),
                 title: str = "Gait report") -> Path:
    """Tables, summary.json and report.html of a session into ``out``; returns report.html's path.
    ``quality`` (report.quality) gets its ``flags`` from the expected sensors and the steps."""
    polygon = None if walkway is None else np.asarray(walkway, dtype=float).reshape(-1, 2)
    s = session(records, t0, polygon if polygon is not None and len(polygon) >= 3 else None)
    quality = dict(quality or {})
    quality["flags"] = list(quality.get("flags", [])) + flags(quality, expected_sensors, s.statistics["counts"])
    agreement = None
    more = dict(extra or {})
    if truth is not None:
        ref = truth.session
        agreement = {k: a.as_dict() for k, a in compare(s, ref).items()}
        more["truth"] = {"matched": matched_counts(s, ref), "agreement": agreement}
    doc = summary_document(s, input_path=input_path, parameters=parameters, extrinsics=extrinsics,
                           sensor_noise=sensor_noise, quality=quality, extra=more)
    write_tables(out, s, doc)
    data = ReportData(s, dict(legs or {}), dict(sensors or {}), walkway=np.zeros((0, 2)) if walkway is None
                      else np.asarray(walkway, dtype=float).reshape(-1, 2), frame=frame,
                      truth=truth.overlay if truth else None, title=title)
    return render(data, doc, out, agreement)
