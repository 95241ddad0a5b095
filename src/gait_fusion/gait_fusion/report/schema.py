"""The columns of the output tables (steps.csv, strides.csv, bouts.csv,
trajectories.csv) and the keys of summary.json: name, type, unit, meaning.
docs/output_schema.md is ``schema_markdown()``; the writers (report.tables)
write exactly these columns, live and offline.

One time convention everywhere: ``*_data_s`` is data time (the recording's
stamps, s; the ROS time of the scans), ``*_rel_s`` the same instant in seconds
since the recording's start (``t0_data_s`` in summary.json: its first scan; a
live session without a recording counts from its first leg observation).
Undefined values are written ``nan`` (CSV) / ``null`` (JSON).
"""
from __future__ import annotations

from dataclasses import dataclass

from gait_fusion.report.phases import PERCENT_KEYS
from gait_fusion.report.statistics import SYMMETRY_KEYS

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Column:
    """One column of an output table."""

    name: str
    type: str
    """'str', 'float', 'int' or 'flag' (0, 1, or empty where it is not known)"""
    unit: str
    doc: str


def _phase_columns(prefix_doc: str) -> list[Column]:
    return [
        Column("stance_time", "float", "s", f"{prefix_doc}stance: foot off - foot contact"),
        Column("swing_time", "float", "s", f"{prefix_doc}swing: next contact of the same foot - foot off"),
        Column("initial_double_support", "float", "s", f"{prefix_doc}opposite foot off - foot contact"),
        Column("single_support", "float", "s", f"{prefix_doc}opposite foot's swing (its contact - its foot off)"),
        Column("terminal_double_support", "float", "s", f"{prefix_doc}foot off - opposite foot contact"),
        Column("double_support", "float", "s", f"{prefix_doc}initial + terminal double support"),
    ]


_TIME = [Column("t_data_s", "float", "s", "contact time (data time)"),
         Column("t_rel_s", "float", "s", "contact time since the recording's start")]

STEPS = [
    Column("side", "str", "", "left / right"),
    *_TIME,
    Column("x", "float", "m", "contact point (shin centre), reference sensor frame"),
    Column("y", "float", "m", "contact point (shin centre), reference sensor frame"),
    Column("step_length", "float", "m", "from the opposite foot's previous contact, along the line of progression"),
    Column("stride_length", "float", "m", "from the same foot's previous contact"),
    Column("step_time", "float", "s", "from the opposite foot's previous contact"),
    Column("stride_time", "float", "s", "from the same foot's previous contact"),
    Column("step_width", "float", "m", "base of support: distance from the opposite foot's line of progression"),
    Column("foot_contact_t", "float", "s", "initial contact (FC), data time"),
    Column("foot_off_t", "float", "s", "foot off (FO) ending this stance, data time"),
    Column("foot_x", "float", "m", "footprint estimate (where a walkway sees the foot)"),
    Column("foot_y", "float", "m", "footprint estimate"),
    Column("foot_contact_inferred", "flag", "", "1: the landing was not seen (a gap in the leg's observations, "
           "a start from standing); foot_contact_t inferred from the walk's other events"),
    Column("foot_off_inferred", "flag", "", "1: foot_off_t inferred from the other foot's contact and the walk's "
           "double support"),
    Column("bout", "int", "", "walking bout (0, 1, ...)"),
    Column("turn", "int", "", "1: a step of a turn (not in the walking statistics)"),
    Column("contact_speed", "float", "m/s", "shin speed at the contact"),
    Column("several_people", "flag", "", "1: a sensor saw a second walker during the step (gait_offline; "
           "empty from the live graph, which does not know)"),
    Column("unseen_time", "float", "s", "longest stretch a leg went unobserved during the swing into this "
           "contact (the trajectory bridged it)"),
    Column("peak_leg_speed", "float", "m/s", "highest speed of either leg during that swing"),
    Column("peak_leg_acceleration", "float", "m/s^2", "highest acceleration of either leg during that swing"),
    *_phase_columns("this stance and its swing: "),
    Column("used", "int", "", "1: in the walking statistics"),
    Column("excluded", "str", "", "why not (empty when used)"),
]
"""steps.csv: one row per foot contact (stance) of either foot, in time order"""

STRIDES = [
    Column("side", "str", "", "left / right"),
    *_TIME,
    Column("bout", "int", "", "walking bout"),
    Column("turn", "int", "", "1: either contact of the stride is a turn step"),
    Column("cycle_time", "float", "s", "gait cycle (stride) time: foot contact to the next of the same foot"),
    Column("stride_length", "float", "m", "to the next contact of the same foot"),
    *_phase_columns(""),
    *[Column(k, "float", "%", f"{k[:-4].replace('_', ' ')} as % of the cycle time") for k in PERCENT_KEYS],
    Column("issue", "str", "", "why a phase is undefined (empty when all are defined)"),
]
"""strides.csv: one row per gait cycle (a contact with a next contact of the same foot in its bout)"""

BOUT_KEYS = ("step_length", "step_time", "step_width", "stance_time", "swing_time", "double_support")
BOUTS = [
    Column("bout", "int", "", "walking bout"),
    Column("t_start_data_s", "float", "s", "first contact (data time)"),
    Column("t_start_rel_s", "float", "s", "first contact since the recording's start"),
    Column("t_end_data_s", "float", "s", "last contact (data time)"),
    Column("t_end_rel_s", "float", "s", "last contact since the recording's start"),
    Column("stances", "int", "", "foot contacts in the bout"),
    Column("steps_used", "int", "", "steps in the walking statistics"),
    Column("turn_steps", "int", "", "steps flagged turn"),
    Column("ambulation_time", "float", "s", "first to last contact in the walking statistics"),
    Column("cadence", "float", "steps/min", "60 (steps - 1) / ambulation time, every non-turn step between them counted"),
    Column("distance", "float", "m", "first to last contact in the walking statistics, along the progression"),
    Column("velocity", "float", "m/s", "distance / ambulation time"),
    *[Column(f"{k}_{stat}", "float", "%" if stat == "cv" else ("m" if "length" in k or "width" in k else "s"),
             f"{k.replace('_', ' ')} {stat} (both sides)") for k in BOUT_KEYS for stat in ("mean", "sd", "cv")],
    *[Column(f"{k}_si", "float", "%", f"{k.replace('_', ' ')} symmetry index 100 (L - R) / (0.5 (L + R))")
      for k in SYMMETRY_KEYS],
]
"""bouts.csv: one row per walking bout"""

TRAJECTORIES = [
    Column("side", "str", "", "left / right"),
    *[Column(c.name, c.type, c.unit, c.doc.replace("contact time", "sample time")) for c in _TIME],
    Column("x", "float", "m", "smoothed shin centre, reference sensor frame"),
    Column("y", "float", "m", "smoothed shin centre"),
    Column("vx", "float", "m/s", "velocity"),
    Column("vy", "float", "m/s", "velocity"),
]
"""trajectories.csv: the smoothed leg trajectories at 100 Hz (offline)"""

TABLES = {"steps.csv": STEPS, "strides.csv": STRIDES, "bouts.csv": BOUTS, "trajectories.csv": TRAJECTORIES}

SUMMARY_KEYS = {
    "schema_version": "this schema's version",
    "t0_data_s": "the recording's start (data time, s): origin of every *_rel_s",
    "input": "the recording: path, size_bytes, sha256 (null for a live session without a recording)",
    "parameters": "the parameters used (shared and gait_fusion's)",
    "extrinsics": "sensor -> [x (m), y (m), yaw (rad)] in the reference frame",
    "sensor_noise": "the configured range_noise_per_m and angle_noise_deg; measured: per sensor the leg "
                    "detector's estimate (offline), source 'measured' when there is one, else 'parameters'",
    "software": "version, git_commit (null outside a git checkout), python",
    "counts": "stances, steps_used, excluded (reason -> steps), phases_undefined (reason -> stances), strides",
    "session": "ambulation_time, distance, cadence, velocity, bouts, statistics[side][parameter] = "
               "{n, mean, sd, cv}, symmetry[parameter] = {left, right, ratio, symmetry_index_pct}",
    "bouts": "per bout: the bouts.csv figures plus statistics and symmetry as in session",
    "quality": "scans, sensors used, observations per sensor, gaps, `people` (sensor -> walker_scans, "
               "several_people_scans, several_people_spans: [first, last] data times of the walker scans with a "
               "second walker in view), `scene` (sensor -> scans, moving_scans: scans in which its scene moved, "
               "leg_detector.detection.scene_motion), flags (no walker, several people, sensor moving, silent "
               "sensors, gaps, undefined phases)",
}
"""summary.json: its keys (more may follow, e.g. the walk summaries left/right/both)"""


def schema_markdown() -> str:
    """docs/output_schema.md's text."""
    lines = ["# Output files: schema", "",
             "Written by `gait_offline -o DIR` and by the live graph (`gait_graph`, `make demo`) with the same",
             "columns (gait_fusion.report.schema; this page is `schema_markdown()`, a test keeps them equal).",
             "", (__doc__ or "").split("\n\n", 1)[1].strip(), ""]
    for name, cols in TABLES.items():
        doc = {"steps.csv": STEPS_DOC, "strides.csv": STRIDES_DOC, "bouts.csv": BOUTS_DOC,
               "trajectories.csv": TRAJECTORIES_DOC}[name]
        lines += [f"## {name}", "", doc, "", "| column | type | unit | meaning |", "|---|---|---|---|"]
        lines += [f"| `{c.name}` | {c.type} | {c.unit or '-'} | {c.doc} |" for c in cols]
        lines.append("")
    lines += ["## summary.json", "", "| key | content |", "|---|---|"]
    lines += [f"| `{k}` | {v} |" for k, v in SUMMARY_KEYS.items()]
    lines += ["", "## report.html and the figures", "",
              "`report.html` is self-contained (figures inline as base64 PNG; no network) and opens offline in any "
              "browser; the same figures are written as PNG beside it: `walk.png` (the walk in the room), "
              "`timeline.png` (speed and gait phases against time). See docs/report.md.", ""]
    return "\n".join(lines)


STEPS_DOC = "One row per foot contact (stance) of either foot, in time order."
STRIDES_DOC = ("One row per gait cycle: a contact with a next contact of the same foot in its bout "
               "(gait_fusion.report.phases).")
BOUTS_DOC = "One row per walking bout (gait_fusion.report.statistics)."
TRAJECTORIES_DOC = "The smoothed leg trajectories, sampled at 100 Hz (offline only)."
