"""report.html: one self-contained page a clinician reads (figures inline as
base64 PNG, inline CSS, no script, no network), with the same figures as PNG
files beside it.

Sections: the key figures; the left/right summary with variability (SD, CV)
and symmetry; the walk in the room; speed and gait phases against time; the
bouts; every step; data quality (flags, gaps, sensors, steps left out and
why); the agreement with the truth when a truth.json is beside the recording.
"""
from __future__ import annotations

import base64
import html
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gait_fusion.report.figures import ReportData, figure_names, timeline_figure, walk_figure
from gait_fusion.report.statistics import PARAMETERS

STEP_TABLE = (("side", "side", ""), ("t_rel_s", "t (s)", "s"), ("step_length", "step length", "m"),
              ("stride_length", "stride length", "m"), ("step_width", "step width", "m"),
              ("step_time", "step time", "s"), ("stride_time", "stride time", "s"),
              ("stance_time", "stance", "s"), ("swing_time", "swing", "s"),
              ("initial_double_support", "initial DS", "s"), ("single_support", "single support", "s"),
              ("terminal_double_support", "terminal DS", "s"), ("bout", "bout", ""), ("turn", "turn", ""),
              ("excluded", "left out", ""))
"""per-step table: steps.csv column, heading, unit"""
OPEN_STEPS = 300
"""a longer per-step table starts folded: a folded table is not laid out, so the page shows at once
(measured: a 10-minute session's 960 rows took the load from ~1.5 to ~5 s, bench/bench_gait_report.py)"""
DECIMALS = 3
"""digits of the values in the tables (the CSV has 6)"""
SUMMARY_ROWS = ("step_length", "stride_length", "step_width", "step_time", "stride_time", "cycle_time",
                "stance_time", "swing_time", "single_support", "initial_double_support", "terminal_double_support",
                "double_support", "stance_time_pct", "swing_time_pct", "single_support_pct", "double_support_pct")

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;margin:1.5em auto;max-width:1200px;
color:#1d2329;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em} h2{font-size:1.2em;border-bottom:1px solid #d0d7de;padding-bottom:.2em;
margin-top:1.6em} .meta{color:#57606a;font-size:.85em}
.cards{display:flex;flex-wrap:wrap;gap:.8em;margin:1em 0} .card{border:1px solid #d0d7de;border-radius:6px;
padding:.6em 1em;min-width:9em} .card b{display:block;font-size:1.4em} .card span{color:#57606a;font-size:.8em}
table{border-collapse:collapse;font-size:.82em;margin:.5em 0} th,td{border:1px solid #d0d7de;padding:.2em .5em;
text-align:right} th{background:#f6f8fa} td.l,th.l{text-align:left} tr.out td{color:#8c959f}
.left{color:#1f5fbf} .right{color:#c0392b} figure{margin:1em 0} figure img{max-width:100%;height:auto}
figcaption{color:#57606a;font-size:.85em} .scroll{max-height:32em;overflow:auto;border:1px solid #d0d7de}
.flag{color:#9a6700}
"""


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _num(v: Any, digits: int = DECIMALS) -> str:
    if v is None:
        return "–"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    return f"{f:.{digits}f}" if math.isfinite(f) else "–"


def _esc(v: Any) -> str:
    return html.escape(str(v))


def _cards(summary: Mapping[str, Any]) -> str:
    ses, counts = summary["session"], summary["counts"]
    items = [(_num(ses["velocity"], 2), "velocity (m/s)"), (_num(ses["cadence"], 1), "cadence (steps/min)"),
             (_num(ses["distance"], 2), "walking distance (m)"), (_num(ses["ambulation_time"], 1),
                                                                  "ambulation time (s)"),
             (f"{counts['steps_used']} / {counts['stances']}", "steps used / contacts"),
             (f"{ses['walking_bouts']} / {ses['bouts']}", "walking bouts / bouts")]
    return '<div class="cards">' + "".join(f"<div class=card><b>{v}</b><span>{k}</span></div>" for v, k in items) \
        + "</div>"


def _summary_table(stats: Mapping[str, Any], sym: Mapping[str, Any]) -> str:
    head = ("<tr><th class=l>parameter</th><th>unit</th><th class=left>left mean ± SD</th><th class=left>CV %</th>"
            "<th class=left>n</th><th class=right>right mean ± SD</th><th class=right>CV %</th><th class=right>n</th>"
            "<th>both mean ± SD</th><th>CV %</th><th>L/R ratio</th><th>symmetry index %</th></tr>")
    rows = []
    for k in SUMMARY_ROWS:
        unit, label = PARAMETERS[k]
        cells = [f"<td class=l>{_esc(label)}</td><td>{unit}</td>"]
        for g in ("left", "right", "both"):
            d = stats[g][k]
            cells.append(f"<td>{_num(d['mean'])} ± {_num(d['sd'])}</td><td>{_num(d['cv'], 1)}</td>")
            if g != "both":
                cells.append(f"<td>{d['n']}</td>")
        s = sym.get(k)
        cells.append(f"<td>{_num(s['ratio'])}</td><td>{_num(s['symmetry_index_pct'], 1)}</td>" if s else
                     "<td></td><td></td>")
        rows.append(f"<tr data-param='{k}'>{''.join(cells)}</tr>")
    return f"<table id=summary>{head}{''.join(rows)}</table>"


def _bouts_table(bouts: Sequence[Mapping[str, Any]]) -> str:
    cols = (("bout", "bout", 0), ("t_start_rel_s", "start (s)", 2), ("t_end_rel_s", "end (s)", 2),
            ("stances", "contacts", 0), ("steps_used", "steps used", 0), ("turn_steps", "turn steps", 0),
            ("cadence", "cadence (steps/min)", 1), ("velocity", "velocity (m/s)", 3), ("distance", "distance (m)", 3))
    head = "<tr>" + "".join(f"<th>{h}</th>" for _, h, _ in cols) + "</tr>"
    body = "".join("<tr>" + "".join(f"<td>{b[k] if d == 0 else _num(b[k], d)}</td>" for k, _, d in cols) + "</tr>"
                   for b in bouts)
    return f"<table id=bouts>{head}{body}</table>"


def _steps_table(steps: Sequence[Mapping[str, Any]]) -> str:
    head = "<tr><th>#</th>" + "".join(f"<th>{h}{f' ({u})' if u else ''}</th>" for _, h, u in STEP_TABLE) + "</tr>"
    rows = []
    for i, r in enumerate(steps):
        cells = [f"<td>{i + 1}</td>"]
        for k, _, _ in STEP_TABLE:
            v = r.get(k)
            if k == "side":
                cells.append(f"<td class='l {v}' data-col={k}>{_esc(v)}</td>")
            elif k in ("bout", "turn"):
                cells.append(f"<td data-col={k}>{int(r[k])}</td>")
            elif k == "excluded":
                cells.append(f"<td class=l data-col={k}>{_esc(v or '')}</td>")
            else:
                cells.append(f"<td data-col={k}>{_num(v)}</td>")
        rows.append(f"<tr class='{'out' if r.get('excluded') else 'in'}'>{''.join(cells)}</tr>")
    state = " open" if len(steps) <= OPEN_STEPS else ""
    return (f"<details id=steps-box{state}><summary>{len(steps)} steps (click to show or hide)</summary>"
            f"<div class=scroll><table id=steps>{head}{''.join(rows)}</table></div></details>")


def _kv_table(items: Mapping[str, Any], table_id: str) -> str:
    if not items:
        return "<p>none</p>"
    rows = "".join(f"<tr><td class=l>{_esc(k)}</td><td class=l>{_esc(_fmt_value(v))}</td></tr>"
                   for k, v in items.items())
    return f"<table id={table_id}>{rows}</table>"


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return _num(v, 4)
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_fmt_value(x)}" for k, x in v.items()) or "none"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt_value(x) for x in v) or "none"
    return "–" if v is None else str(v)


def _agreement_table(agreement: Mapping[str, Mapping[str, Any]]) -> str:
    head = "<tr><th class=l>parameter</th><th>unit</th><th>n</th><th>bias</th><th>RMSE</th><th>ICC(2,1)</th></tr>"
    rows = "".join(f"<tr><td class=l>{_esc(PARAMETERS[k][1])}</td><td>{PARAMETERS[k][0]}</td><td>{a['n']}</td>"
                   f"<td>{_num(a['bias'], 4)}</td><td>{_num(a['rmse'], 4)}</td><td>{_num(a['icc'], 3)}</td></tr>"
                   for k, a in agreement.items())
    return f"<table id=agreement>{head}{rows}</table>"


def render(data: ReportData, summary: Mapping[str, Any], out: Path,
           agreement: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write report.html and its figures' PNGs into ``out``; returns the page's path."""
    out.mkdir(parents=True, exist_ok=True)
    names = figure_names()
    walk_png = _data_uri(walk_figure(data, out / names["walk"]))
    timeline_png = _data_uri(timeline_figure(data, out / names["timeline"]))
    ses, counts = summary["session"], summary["counts"]
    inp = summary.get("input") or {}
    sw = summary.get("software") or {}
    quality = dict(summary.get("quality") or {})
    excluded = {**{f"left out: {k}": v for k, v in counts["excluded"].items()},
                **{f"phase undefined: {k}": v for k, v in counts["phases_undefined"].items()}}
    flags = quality.pop("flags", [])
    meta = (f"input: {_esc(inp.get('path', 'live session'))}"
            + (f" ({inp['size_bytes']} bytes, sha256 {inp['sha256'][:16]}…)" if inp else "")
            + f" · recording start {summary['t0_data_s']:.3f} s (data time) · software {_esc(sw.get('version'))}"
            f" commit {_esc(sw.get('git_commit'))} · written {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}")
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<meta name=viewport content='width=device-width,initial-scale=1'>",
        f"<title>{_esc(data.title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{_esc(data.title)}</h1><p class=meta>{meta}</p>",
        _cards(summary),
        "<h2 id=summary-head>Left / right summary: mean ± SD, variability (CV), symmetry</h2>",
        "<p class=meta>non-turn steps; symmetry index = 100 (L − R) / (0.5 (L + R)); DS = double support</p>",
        _summary_table(ses["statistics"], ses["symmetry"]),
        "<h2>The walk in the room</h2>",
        f"<figure id=fig-walk><img src='{walk_png}' alt='the walk in the room'><figcaption>sensors (triangles, heading ray, shaded field of view), "
        "walkway, smoothed shin paths, footprints numbered in time order (open circles: turn steps)"
        f"{', x: truth' if data.truth else ''}. Also {names['walk']}.</figcaption></figure>",
        "<h2>Speed and gait phases against time</h2>",
        f"<figure id=fig-timeline><img src='{timeline_png}' alt='speed and gait phases against time'><figcaption>Also {names['timeline']}.</figcaption></figure>",
        "<h2>Bouts</h2>", _bouts_table(summary["bouts"]),
        f"<h2>Every step ({len(data.session.steps)})</h2>", _steps_table(data.session.steps),
        "<h2>Data quality</h2>",
        ("".join(f"<p class=flag>⚠ {_esc(f)}</p>" for f in flags) if flags else "<p>no flags</p>"),
        _kv_table(quality, "quality"),
        "<h3>Steps left out and phases undefined</h3>", _kv_table(excluded, "excluded"),
    ]
    if agreement:
        parts += ["<h2>Against the truth (truth.json beside the recording)</h2>",
                  "<p class=meta>measured − true over the matched steps; ICC(2,1): Shrout &amp; Fleiss 1979</p>",
                  _agreement_table(agreement)]
    parts.append("</body></html>")
    page = out / "report.html"
    page.write_text("\n".join(parts), encoding="utf-8")
    return page
