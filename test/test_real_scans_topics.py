"""Other people's recordings through gait_offline: a leg_tracker bag (topic
``right_scan``, a Hokuyo-class laser) mapped to a sensor with --topic is read,
its noise measured into summary.json; without the mapping the error lists the
recording's LaserScan topics (exit 3); a mapping to an unknown sensor, a
malformed --topic or a bad scan_order is one line, exit 2."""
import json
import os
from pathlib import Path

import pytest

from gait_fusion.core.validity import SEVERAL_STEP
from gait_fusion.offline.gait_offline import main as gait_offline
from gait_fusion.report.statistics import EXCLUDED_SEVERAL
from gait_fusion.report.tables import step_records

DATA = Path(os.environ["GAIT_REAL_SCANS"])
BAG = DATA / "positive_1.bag"

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not BAG.exists(), reason=f"no real scans in {DATA}")]


@pytest.fixture
def params(tmp_path: Path) -> Path:
    p = tmp_path / "hog.yaml"
    p.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n")
    return p


def test_the_outcome_line_states_the_reports_figures(tmp_path: Path, params: Path, capsys) -> None:
    """positive_5: 41 stances, most of them turns or steps over a gap, one step in the walking
    statistics: the closing line says so, with the session's figures of summary.json (the
    tally over every contact said 76 steps/min and 1.86 m/s, and 8.1 m/s on positive_3)."""
    out = tmp_path / "out"
    assert gait_offline([str(DATA / "positive_5.bag"), "--params", str(params), "--topic", "right_scan:=hog",
                         "-o", str(out), "--quiet"]) == 0
    line = next(x for x in capsys.readouterr().err.splitlines() if "stances" in x)
    summary = json.loads((out / "summary.json").read_text())
    counts, session = summary["counts"], summary["session"]
    assert f"{counts['stances']} stances, {counts['steps_used']} step" in line, line
    def fig(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)
    assert (f"cadence {fig(session['cadence'], '.1f')} steps/min, velocity {fig(session['velocity'], '.3f')} m/s"
            in line), line
    # a cadence is steps over the time they took: within a human's (statistics.walk_figures)
    assert session["cadence"] is None or 20.0 <= session["cadence"] <= 300.0, session
    top = max(counts["excluded"].items(), key=lambda kv: kv[1])
    assert f"{top[1]} {top[0].split(' (')[0]}" in line, line


def test_mapped_topic_is_read_and_measured(tmp_path: Path, params: Path) -> None:
    assert gait_offline([str(BAG), "--params", str(params), "--topic", "right_scan:=hog",
                         "-o", str(tmp_path / "out"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["scans"] == 400
    measured = summary["sensor_noise"]["measured"]["hog"]
    # the bag's laser: a ~3 mm floor, 1 mm range steps, 7.5 Hz (as the estimator's tests measure it)
    assert 0.001 <= measured["range_noise_floor_m"] <= 0.01
    assert set(measured["range_steps_m"].values()) == {0.001}
    assert measured["scan_period_s"] == pytest.approx(0.1333, abs=0.001)


def test_yaml_topics_map(tmp_path: Path) -> None:
    p = tmp_path / "hog.yaml"
    p.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n    topics: {hog: right_scan}\n")
    assert gait_offline([str(BAG), "--params", str(p), "-o", str(tmp_path / "out"), "--quiet"]) == 0


def test_unmapped_lists_the_topics(tmp_path: Path, params: Path, capsys: pytest.CaptureFixture) -> None:
    assert gait_offline([str(BAG), "--params", str(params), "-o", str(tmp_path / "out"), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "its LaserScan topics: right_scan" in err and "--topic" in err


@pytest.mark.parametrize("extra, says", [(["--topic", "right_scan:=lidar9"], "lidar9"),
                                         (["--topic", "right_scan=hog"], "--topic"),
                                         ([], "scan_order.hog")])
def test_bad_mapping_is_one_line(tmp_path: Path, params: Path, capsys: pytest.CaptureFixture,
                                 extra: list[str], says: str) -> None:
    if not extra:
        params.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n    scan_order: {hog: backwards}\n")
        extra = ["--topic", "right_scan:=hog"]
    assert gait_offline([str(BAG), "--params", str(params), *extra, "-o", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and "Traceback" not in err[0], err


def test_calibrate_bag_reads_a_mapped_topic(tmp_path: Path, params: Path, capsys: pytest.CaptureFixture) -> None:
    """No cylinder in the bag (people walking): the mapped topic's scans are read (no 'no scans on'
    warning; the calibration fails for want of cylinders), and without the mapping the warning lists
    the bag's topics."""
    from multi_calib.calibrate_bag import run as calibrate_bag

    assert calibrate_bag([str(BAG), "--params", str(params), "--topic", "right_scan:=hog",
                          "-o", str(tmp_path / "x.yaml")]) == 1
    err = capsys.readouterr().err
    assert "no scans on" not in err and "cylinder position" in err, err
    assert calibrate_bag([str(BAG), "--params", str(params), "-o", str(tmp_path / "x.yaml")]) == 1
    assert "its LaserScan topics: right_scan" in capsys.readouterr().err
    assert calibrate_bag([str(BAG), "--params", str(params), "--topic", "right_scan:=other",
                          "-o", str(tmp_path / "x.yaml")]) == 2


def test_gait_graph_replays_a_mapped_topic(tmp_path: Path) -> None:
    """gait_graph's replay of another person's recording: the mapped topic is replayed as /<s>/scan
    (replay --topics TOPIC --remap TOPIC:=/<s>/scan); the config's topics map does the same."""
    from gait_fusion.graph.plan import plan

    config = tmp_path / "graph.yaml"
    config.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n")
    specs = plan(config, f"replay:{BAG}", resolve=lambda pkg, exe: exe, run_dir=tmp_path,
                 topics={"hog": "right_scan"})
    replay = next(s for s in specs if s.name == "replay").command
    assert replay[replay.index("--topics") + 1] == "right_scan"
    assert replay[replay.index("--remap") + 1] == "right_scan:=/hog/scan"
    config.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n    topics: {hog: right_scan}\n")
    replay = next(s for s in plan(config, f"replay:{BAG}", resolve=lambda pkg, exe: exe, run_dir=tmp_path)
                  if s.name == "replay").command
    assert "right_scan:=/hog/scan" in replay
    with pytest.raises(ValueError, match="not one of sensors"):
        plan(config, f"replay:{BAG}", resolve=lambda pkg, exe: exe, run_dir=tmp_path, topics={"x": "right_scan"})


NEGATIVE = DATA / "negative_2_three_lasers.bag"


def test_flags_name_a_recording_without_a_walker() -> None:
    """quality.flags: no stance in the session -> the no-walker flag, first; a stance -> none."""
    from gait_fusion.report.quality import NO_WALKER, flags
    assert flags({}, [], {"stances": 0})[0] == NO_WALKER
    assert NO_WALKER not in flags({}, [], {"stances": 3})


def test_flags_name_several_people() -> None:
    """quality.flags: a sensor whose walker had a second walker in view in at least half of its
    scans flags several people; less, or no walker scan, does not."""
    from gait_fusion.report.quality import flags
    people = {"a": {"walker_scans": 100, "several_people_scans": 50}, "b": {"walker_scans": 100,
                                                                           "several_people_scans": 49}}
    out = [f for f in flags({"people": people}, [], {"stances": 3}) if f.startswith("several people")]
    assert len(out) == 1 and "50 of 100 walker scans (a)" in out[0] and "(b)" not in out[0], out
    assert not [f for f in flags({"people": {"a": {"walker_scans": 0, "several_people_scans": 0}}}, [],
                                 {"stances": 3}) if f.startswith("several")]


@pytest.mark.skipif(not (DATA / "demo_stationary_simple_environment.bag").exists(), reason="no demo bag")
def test_room_with_several_people_is_flagged(tmp_path: Path, params: Path) -> None:
    """demo_stationary_simple_environment.bag (people walking past a still laser): summary.json
    counts the scans with a second walker in view and flags several people."""
    bag = DATA / "demo_stationary_simple_environment.bag"
    assert gait_offline([str(bag), "--params", str(params), "--topic", "/scan:=hog",
                         "-o", str(tmp_path / "out"), "--quiet"]) == 0
    quality = json.loads((tmp_path / "out" / "summary.json").read_text())["quality"]
    people = quality["people"]["hog"]
    assert people["several_people_scans"] >= 0.5 * people["walker_scans"] > 0, people   # measured 507 of 845
    assert any(f.startswith("several people") for f in quality["flags"]), quality["flags"]
    # and per step: the steps taken while a second walker was in view say so, and are left out
    spans = people["several_people_spans"]
    assert spans and all(a <= b for a, b in spans), spans
    rows = step_records(tmp_path / "out" / "steps.csv")
    crowded = [r for r in rows if r["several_people"] == 1]
    assert crowded and all(r["used"] == 0 and r["excluded"].startswith("several people") for r in crowded
                           if r["excluded"] in ("", EXCLUDED_SEVERAL)), crowded
    for r in crowded:
        assert any(a <= r["t_data_s"] and r["t_data_s"] - (r["step_time"] if r["step_time"] == r["step_time"]
                                                              else SEVERAL_STEP) <= b for a, b in spans), r


@pytest.mark.skipif(not NEGATIVE.exists(), reason=f"no {NEGATIVE}")
@pytest.mark.parametrize("laser", ["/left_scan", "/rear_scan", "/right_scan"])
def test_empty_room_gives_no_contact(tmp_path: Path, params: Path, laser: str) -> None:
    """negative_2_three_lasers.bag (empty rooms seen from a moving robot: the furniture moves in the
    sensor frame): no contact and the no-walker flag, on each laser (measured 3 / 11 / 16 contacts
    without SideParams.gait_confirm)."""
    from gait_fusion.report.quality import NO_WALKER
    assert gait_offline([str(NEGATIVE), "--params", str(params), "--topic", f"{laser}:=hog",
                         "-o", str(tmp_path / "out"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["counts"]["stances"] == 0, summary["counts"]
    assert NO_WALKER in summary["quality"]["flags"]
    scene = summary["quality"]["scene"]["hog"]
    assert scene["moving_scans"] >= 0.8 * scene["scans"], scene      # the robot moves (measured 92-93 %)
    assert any(f.startswith("sensor moving") for f in summary["quality"]["flags"]), summary["quality"]["flags"]


def test_a_still_laser_is_not_flagged_moving(tmp_path: Path, params: Path) -> None:
    """positive_1.bag (a still laser, people walking in front of it): no scan with a moving scene."""
    assert gait_offline([str(BAG), "--params", str(params), "--topic", "right_scan:=hog",
                         "-o", str(tmp_path / "out"), "--quiet"]) == 0
    quality = json.loads((tmp_path / "out" / "summary.json").read_text())["quality"]
    assert quality["scene"]["hog"]["moving_scans"] == 0, quality["scene"]
    assert not any(f.startswith("sensor moving") for f in quality["flags"]), quality["flags"]


def test_gait_graph_gives_each_detector_its_scan_order(tmp_path: Path) -> None:
    """``scan_order: {<s>: ORDER}`` in the config's /** (what gait_offline and calibrate_bag read)
    becomes sensor <s>'s detector's scan_order (the graph's settings file, the last of each node's
    parameter files); a bad order is one line naming the key."""
    import yaml

    from gait_fusion.graph.plan import SETTINGS_FILE, plan

    config = tmp_path / "graph.yaml"
    config.write_text("/**:\n  ros__parameters:\n    sensors: [hog, pig]\n    scan_order: {hog: reversed}\n")
    specs = plan(config, f"replay:{BAG}", resolve=lambda pkg, exe: exe, run_dir=tmp_path,
                 topics={"hog": "right_scan", "pig": "right_scan"})
    settings = yaml.safe_load((tmp_path / SETTINGS_FILE).read_text())
    assert settings["hog_legs"]["ros__parameters"] == {"sensor": "hog", "scan_order": "reversed"}
    assert settings["pig_legs"]["ros__parameters"] == {"sensor": "pig"}
    assert all(str(tmp_path / SETTINGS_FILE) in s.command for s in specs if s.name.endswith("_legs"))
    config.write_text("/**:\n  ros__parameters:\n    sensors: [hog]\n    scan_order: {hog: backwards}\n")
    with pytest.raises(ValueError, match=r"^scan_order.hog: expected one of \['auto', 'acquisition', 'reversed'\], "
                                         r"got 'backwards'$"):
        plan(config, f"replay:{BAG}", resolve=lambda pkg, exe: exe, run_dir=tmp_path)
