"""report.html in a real headless Chromium: what a person sees (no console
error, no network, the figures drawn, the step table's numbers = steps.csv)."""
import math

import numpy as np
import pytest

from gait_fusion.report import read_csv, write_report
from gait_fusion.report.html import DECIMALS, STEP_TABLE
from gait_fusion.testing.browser import find_chromium, view_page
from gait_fusion.testing.walkway import AnalyticWalk

PROBE = """(() => {
  const figs = [...document.querySelectorAll('figure')].map(f => {
    const img = f.querySelector('img'); const box = img ? img.getBoundingClientRect() : {width: 0, height: 0};
    return {id: f.id, width: box.width, height: box.height, decoded: img ? img.complete && img.naturalWidth : 0,
            inline: img ? img.src.startsWith('data:image/png;base64,') : false};
  });
  const rows = [...document.querySelectorAll('#steps tr')].slice(1).map(
    tr => Object.fromEntries([...tr.querySelectorAll('td[data-col]')].map(td => [td.dataset.col, td.textContent])));
  const summary = [...document.querySelectorAll('#summary tr[data-param]')].map(tr => tr.dataset.param);
  return {figs, rows, summary, title: document.title, text: document.body.innerText.length};
})()"""


@pytest.fixture(scope="module")
def chromium():
    exe = find_chromium()
    if exe is None:
        pytest.fail("chromium is not installed: run tools/setup.sh (it installs it with apt) or "
                    "apt-get install -y chromium")
    return exe


def legs_of(recs):
    """Shin paths through the analytic footprints (a straight line per foot at the footprint's y)."""
    out = {}
    for side in ("left", "right"):
        r = [x for x in recs if x["side"] == side]
        t = np.linspace(r[0]["t"] - 0.5, r[-1]["t"] + 0.5, 500)
        out[side] = (t, np.column_stack([np.interp(t, [x["t"] for x in r], [x["x"] for x in r]),
                                         np.full(len(t), r[0]["y"])]))
    return out


def test_report_as_a_person_sees_it(tmp_path, chromium):
    recs = AnalyticWalk(bouts=2, turn_bouts=(1,), stance={"right": 0.6875, "left": 0.5625}).records()
    page = write_report(tmp_path, recs, t0=1020.0, legs=legs_of(recs),
                        sensors={"lidar1": (0.0, 0.0, 0.0), "lidar2": (3.0, 1.5, -2.0)},
                        walkway=np.array([[-0.5, -1.0], [8.0, -1.0], [8.0, 1.0], [-0.5, 1.0]]))
    for png in ("walk.png", "timeline.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    view = view_page(page, PROBE, chromium)
    assert view.errors == []
    v = view.value
    assert [f["id"] for f in v["figs"]] == ["fig-walk", "fig-timeline"]
    for f in v["figs"]:
        assert f["inline"] and f["decoded"] > 300 and f["width"] > 300 and f["height"] > 150, f
    assert "step_length" in v["summary"] and "double_support" in v["summary"]
    csv_rows = read_csv(tmp_path / "steps.csv")
    assert len(v["rows"]) == len(csv_rows) == 24
    for shown, row in zip(v["rows"], csv_rows):
        for key, _, _ in STEP_TABLE:
            want = row[key]
            if key in ("side", "excluded"):
                assert shown[key] == want
            elif key in ("bout", "turn"):
                assert int(shown[key]) == want
            elif math.isfinite(want):
                assert float(shown[key]) == pytest.approx(want, abs=0.5 * 10 ** -DECIMALS + 1e-12), (key, shown, row)
            else:
                assert shown[key] == "–"


def test_checker_sees_console_errors_and_network(tmp_path, chromium):
    page = tmp_path / "bad.html"
    page.write_text("<!DOCTYPE html><html><body><script>console.error('broken figure')</script>"
                    "<img src='http://192.0.2.1/x.png'></body></html>")
    view = view_page(page, "document.title", chromium)
    assert "broken figure" in view.errors
    assert any("192.0.2.1" in e for e in view.errors)
