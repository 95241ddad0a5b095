"""The session's tables (report.schema) from its step records, written the same
way live (the graph's released steps) and offline (gait_offline): steps.csv,
strides.csv, bouts.csv, trajectories.csv and summary.json with the input's
identity, the parameters, extrinsics, sensor noise and software version."""
from __future__ import annotations

import csv
import hashlib
import json
import math
import platform
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gait_fusion.report.phases import PERCENT_KEYS, PHASE_KEYS, Phases, gait_phases
from gait_fusion.report.schema import BOUT_KEYS, BOUTS, SCHEMA_VERSION, STEPS, STRIDES, TRAJECTORIES, Column
from gait_fusion.report.statistics import SYMMETRY_KEYS, exclusion, trial_statistics
from gait_fusion.report.steptable import EVIDENCE_KEYS, INFERRED_KEYS, StepTable, step_table

STANCE_PHASES = ("stance_time", "swing_time", "initial_double_support", "single_support",
                 "terminal_double_support", "double_support")


@dataclass
class Session:
    """A session's step table, phases and statistics, and its rows for every table."""

    table: StepTable
    phases: Phases
    statistics: dict[str, Any]
    t0: float
    steps: list[dict[str, Any]]
    strides: list[dict[str, Any]]
    bouts: list[dict[str, Any]]


def step_rows(table: StepTable, phases: Phases, t0: float, walkway: np.ndarray | None = None
              ) -> list[dict[str, Any]]:
    """steps.csv rows (schema.STEPS keys), in time order."""
    why = exclusion(table, walkway)
    cols = table.columns
    out = []
    for i in range(len(table)):
        row: dict[str, Any] = {"side": table.side[i], "t_data_s": cols["t"][i], "t_rel_s": cols["t"][i] - t0}
        for k in ("x", "y", "step_length", "stride_length", "step_time", "stride_time", "step_width",
                  "foot_contact_t", "foot_off_t", "foot_x", "foot_y"):
            row[k] = cols[k][i]
        row.update({k: int(cols[k][i]) if np.isfinite(cols[k][i]) else "" for k in INFERRED_KEYS})
        crowded = cols["several_people"][i]
        row.update(bout=int(table.bout[i]), turn=int(table.turn[i]), contact_speed=cols["contact_speed"][i],
                   several_people=int(crowded) if np.isfinite(crowded) else "")
        row.update({k: cols[k][i] for k in EVIDENCE_KEYS})
        row.update({k: phases[k][i] for k in STANCE_PHASES})
        row.update(used=int(why[i] == ""), excluded=why[i])
        out.append(row)
    return out


def stride_rows(table: StepTable, phases: Phases, t0: float) -> list[dict[str, Any]]:
    """strides.csv rows: every stance that begins a gait cycle."""
    out = []
    for i in np.flatnonzero(phases.is_stride):
        t = table["t"][i]
        row: dict[str, Any] = {"side": table.side[i], "t_data_s": t, "t_rel_s": t - t0, "bout": int(table.bout[i]),
                               "turn": int(phases.stride_turn[i]),
                               "stride_length": table["stride_length"][phases.next_contact[i]]}
        row.update({k: phases[k][i] for k in PHASE_KEYS + PERCENT_KEYS})
        row["issue"] = phases.issue[i]
        out.append(row)
    return out


def bout_rows(statistics: dict[str, Any]) -> list[dict[str, Any]]:
    """bouts.csv rows from trial_statistics' bouts."""
    out = []
    for b in statistics["bouts"]:
        row = {c.name: b[c.name] for c in BOUTS if c.name in b}
        both = b["statistics"]["both"]
        for k in BOUT_KEYS:
            row.update({f"{k}_{s}": both[k][s] for s in ("mean", "sd", "cv")})
        row.update({f"{k}_si": b["symmetry"][k]["symmetry_index_pct"] for k in SYMMETRY_KEYS})
        out.append(row)
    return out


def session(records: Iterable[Any], t0: float | None = None, walkway: np.ndarray | None = None) -> Session:
    """Tables of a session from its step records; ``t0`` = the recording's start
    (data time; default: the first contact)."""
    table = step_table(records)
    phases = gait_phases(table)
    if t0 is None:
        t0 = float(table["t"][0]) if len(table) else 0.0
    stats = trial_statistics(table, phases, t0, walkway)
    return Session(table, phases, stats, t0, step_rows(table, phases, t0, walkway), stride_rows(table, phases, t0),
                   bout_rows(stats))


# ------------------------------------------------------------------ writing
def _cell(c: Column, v: Any) -> str:
    if c.type == "str":
        return "" if v is None else str(v)
    if c.type == "int":
        return str(int(v))
    if c.type == "flag":
        return "" if v is None or v == "" else str(int(v))       # empty: not known
    f = float(v) if v is not None else math.nan
    return f"{f:.6f}" if math.isfinite(f) else "nan"


def write_csv(path: Path, columns: Sequence[Column], rows: Iterable[Mapping[str, Any]]) -> None:
    """One table: the schema's columns in order (a missing key is undefined)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([c.name for c in columns])
        for r in rows:
            w.writerow([_cell(c, r.get(c.name, 0 if c.type == "int" else None)) for c in columns])


def read_csv(path: Path, columns: Sequence[Column] = STEPS) -> list[dict[str, Any]]:
    """Rows of a written table, typed by the schema (str, float with nan, int, flag: 0 / 1 or None)."""
    types = {c.name: c.type for c in columns}
    conv: dict[str, Any] = {"str": str, "float": float, "int": int, "flag": lambda v: int(v) if v != "" else None}
    with open(path, encoding="utf-8", newline="") as fh:
        return [{k: conv[types.get(k, "str")](v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_trajectories(path: Path, trajectories: Mapping[str, Any], t0: float, rate_hz: float = 100.0) -> None:
    """trajectories.csv from SplineTrajectory objects (``sample(rate_hz)`` -> t, p, v)."""
    rows = []
    for side, tr in trajectories.items():
        t, p, v = tr.sample(rate_hz)
        rows += [{"side": side, "t_data_s": a, "t_rel_s": a - t0, "x": b[0], "y": b[1], "vx": c[0], "vy": c[1]}
                 for a, b, c in zip(t.tolist(), p[:, :2].tolist(), v[:, :2].tolist())]
    write_csv(path, TRAJECTORIES, rows)


def json_safe(value: Any) -> Any:
    """NaN/inf -> None, numpy scalars -> Python, recursively (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def input_identity(path: Path | None) -> dict[str, Any] | None:
    """path, size_bytes and sha256 of a recording (a directory: its files in name order, each as
    its relative path and content)."""
    if path is None:
        return None
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    h = hashlib.sha256()
    size = 0
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
                size += len(chunk)
    return {"path": str(path.resolve()), "size_bytes": size, "sha256": h.hexdigest(),
            "files": [str(f.relative_to(path)) for f in files] if path.is_dir() else None}


def software() -> dict[str, Any]:
    """The package version, the git commit of the checkout it runs from (None outside one)."""
    try:
        from importlib.metadata import version
        ver: str | None = version("gait_fusion")
    except Exception:   # not installed as a distribution
        ver = None
    commit = None
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5)
            commit += "-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else ""
    except (OSError, subprocess.SubprocessError):
        pass
    return {"version": ver, "git_commit": commit, "python": platform.python_version()}


def summary_document(s: Session, *, input_path: Path | None = None, parameters: Mapping[str, Any] | None = None,
                     extrinsics: Mapping[str, Sequence[float]] | None = None,
                     sensor_noise: Mapping[str, Any] | None = None, quality: Mapping[str, Any] | None = None,
                     extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """summary.json's content (schema.SUMMARY_KEYS, then ``extra``)."""
    doc: dict[str, Any] = {"schema_version": SCHEMA_VERSION, "t0_data_s": s.t0,
                           "input": input_identity(input_path), "parameters": dict(parameters or {}),
                           "extrinsics": {k: list(v) for k, v in (extrinsics or {}).items()},
                           "sensor_noise": dict(sensor_noise or {}), "software": software(),
                           "counts": s.statistics["counts"], "session": s.statistics["session"],
                           "bouts": s.statistics["bouts"], "quality": dict(quality or {})}
    doc.update(extra or {})
    return json_safe(doc)


def write_tables(out: Path, s: Session, summary: Mapping[str, Any]) -> None:
    """steps.csv, strides.csv, bouts.csv and summary.json into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "steps.csv", STEPS, s.steps)
    write_csv(out / "strides.csv", STRIDES, s.strides)
    write_csv(out / "bouts.csv", BOUTS, s.bouts)
    (out / "summary.json").write_text(json.dumps(json_safe(dict(summary)), indent=2, allow_nan=False),
                                      encoding="utf-8")


def step_records(path: Path) -> list[dict[str, Any]]:
    """steps.csv rows as step records: typed by the schema, with the record's
    time key ``t`` (= ``t_data_s``) as in gait_fusion.core.gait_parameters.FIELDS
    and the /gait/parameters values."""
    return [{**r, "t": r["t_data_s"]} for r in read_csv(Path(path), STEPS)]
