"""Bad input to the installed executables is one line naming the file, the key
and what is expected, exit 2, no traceback; what would be silently accepted is
refused with the reason; calibrate_bag names the radius the data show."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
TRIANGLE = ROOT / "config" / "triangle.yaml"
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"


def exe(package: str, name: str) -> str:
    path = ROOT / "install" / package / "lib" / package / name
    assert path.exists(), f"{path} missing: run make setup"
    return str(path)


def run(command: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL, cwd=cwd)


def one_line(proc: subprocess.CompletedProcess[str], prog: str) -> str:
    """The refusal: exit 2, no traceback, one stderr line starting with the program's name."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and re.match(rf"{prog}( \[\w+\])?: ", lines[0]), proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def bad_params(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("params")
    files = {
        "malformed": "/**:\n  ros__parameters:\n    sensors: [lidar1, lidar2\n",
        "wrong_type": "/**:\n  ros__parameters:\n    sensors: 5\n",
        "stray_extrinsics": "/**:\n  ros__parameters:\n    extrinsics:\n      lidar9: [1.0, 2.0, 0.0]\n",
    }
    out = {}
    for name, text in files.items():
        out[name] = d / f"{name}.yaml"
        out[name].write_text(text)
    return out


@pytest.mark.parametrize("prog, package", [("gait_offline", "gait_fusion"), ("calibrate_bag", "multi_calib")])
def test_offline_tools_name_file_and_key(prog: str, package: str, bad_params: dict[str, Path],
                                         tmp_path: Path) -> None:
    out = ["-o", str(tmp_path / ("out" if prog == "gait_offline" else "ext.yaml"))]
    tool = exe(package, prog)
    malformed = one_line(run([tool, str(SHIPPED), "--params", str(bad_params["malformed"]), *out]), prog)
    assert re.search(rf"--params {re.escape(str(bad_params['malformed']))}: not valid YAML at line 4, column \d+",
                     malformed), malformed
    typed = one_line(run([tool, str(SHIPPED), "--params", str(bad_params["wrong_type"]), *out]), prog)
    assert typed == f"{prog}: sensors: expected a list of sensor names, got 5 (set in {bad_params['wrong_type']})"
    stray = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "--params",
                          str(bad_params["stray_extrinsics"]), *out]), prog)
    assert stray.startswith(f"{prog}: extrinsics.lidar9: 'lidar9' is not in sensors ['lidar1', 'lidar2', 'lidar3']")
    assert stray.endswith(f"(set in {bad_params['stray_extrinsics']})"), stray
    missing = one_line(run([tool, str(SHIPPED), "--params", str(tmp_path / "none.yaml"), *out]), prog)
    assert missing == f"{prog}: --params {tmp_path / 'none.yaml'}: does not exist"


def test_gait_offline_output_directory_is_checked_before_reading(tmp_path: Path) -> None:
    tool = exe("gait_fusion", "gait_offline")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    line = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(a_file), "--quiet"]),
                    "gait_offline")
    assert line.startswith(f"gait_offline: -o {a_file}: is a file; expected a directory")
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "steps.csv").write_text("kept\n")
    refused = run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(earlier)])
    line = one_line(refused, "gait_offline")
    assert "directory exists and is not empty" in line and "--force" in line
    assert "[gait_offline]" not in refused.stderr   # refused before reading: no progress line
    assert (earlier / "steps.csv").read_text() == "kept\n"
    unwritable = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", "/proc/none/out"]),
                          "gait_offline")
    assert unwritable.startswith("gait_offline: -o /proc/none/out: cannot create the directory")
    forced = run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(earlier), "--force", "--quiet"])
    assert forced.returncode == 0, forced.stderr
    assert (earlier / "steps.csv").read_text() != "kept\n"


def test_calibrate_bag_output_file(tmp_path: Path) -> None:
    tool = exe("multi_calib", "calibrate_bag")
    line = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(tmp_path)]), "calibrate_bag")
    assert line == f"calibrate_bag: -o {tmp_path}: is a directory; expected the path of the extrinsics YAML to write"
    earlier = tmp_path / "extrinsics.yaml"
    earlier.write_text("kept\n")
    line = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(earlier)]), "calibrate_bag")
    assert "exists already" in line and "--force" in line
    assert earlier.read_text() == "kept\n"
    line = one_line(run([tool, str(SHIPPED), "--params", str(TRIANGLE), "-o", str(tmp_path / "no" / "x.yaml")]),
                    "calibrate_bag")
    assert line == f"calibrate_bag: -o {tmp_path / 'no' / 'x.yaml'}: directory {tmp_path / 'no'} does not exist"


@pytest.fixture(scope="module")
def calib_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated calibration session: the 0.10 m cylinder at five positions (sim CYLINDER_RADIUS)."""
    session = tmp_path_factory.mktemp("calib") / "session"
    done = run([exe("lidar_driver", "sim_record"), "--layout", "triangle", "--kind", "calib", "--seed", "1",
                "--no-plot", "-o", str(session)])
    assert done.returncode == 0, done.stderr
    return session


def test_calibrate_bag_names_the_radius_the_data_show(calib_session: Path, tmp_path: Path) -> None:
    from lidar_driver.sim.scene import CYLINDER_RADIUS

    config = yaml.safe_load(TRIANGLE.read_text())
    config["/**"]["ros__parameters"]["cylinder_radius"] = 0.05
    wrong = tmp_path / "radius_005.yaml"
    wrong.write_text(yaml.safe_dump(config))
    out = tmp_path / "ext.yaml"
    proc = run([exe("multi_calib", "calibrate_bag"), str(calib_session), "--params", str(wrong), "-o", str(out)])
    assert proc.returncode == 1, proc.stderr
    found = re.search(r"the data show stationary round objects of radius (\d+\.\d+) m \(episodes: "
                      r"lidar1 (\d+), lidar2 (\d+), lidar3 (\d+)\)", proc.stderr)
    assert found is not None, proc.stderr
    # the free-radius fit of ~100 points per episode has sd ~0.3-2 mm (the survey's own sd): 5 mm bound
    assert float(found.group(1)) == pytest.approx(CYLINDER_RADIUS, abs=0.005)
    assert [int(n) for n in found.groups()[1:]] == [5, 5, 5]   # the session's five positions, every sensor
    assert "cylinder_radius is 0.050 m" in proc.stderr
    assert not out.exists()


def test_calibrate_bag_times_from_the_first_scan(calib_session: Path, tmp_path: Path) -> None:
    """Positions print in seconds from the first scan, the unit --window takes: the
    printed window of a position, given back as --window, captures that position."""
    tool = exe("multi_calib", "calibrate_bag")
    proc = run([tool, str(calib_session), "--params", str(TRIANGLE), "-o", str(tmp_path / "auto.yaml")])
    assert proc.returncode == 0, proc.stderr
    windows = re.findall(r"^position \d+: t = (\d+\.\d+) \.\. (\d+\.\d+) s, seen by", proc.stdout, re.M)
    assert len(windows) == 5, proc.stdout
    assert all(float(a) < 60.0 for a, _ in windows)   # a 15 s session, not 1.7e9 s
    args = [a for t0, t1 in windows for a in ("--window", f"{t0}:{t1}")]
    again = run([tool, str(calib_session), "--params", str(TRIANGLE), "-o", str(tmp_path / "win.yaml"), *args])
    assert again.returncode == 0, again.stderr
    assert re.findall(r"^position \d+: t = (\d+\.\d+) \.\. (\d+\.\d+) s", again.stdout, re.M) == windows


def test_recorders_output_directory(tmp_path: Path) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    sim = exe("lidar_driver", "sim_record")
    base = ["--duration", "0.5", "--no-plot"]
    line = one_line(run([sim, "-o", str(a_file), *base]), "sim_record")
    assert line == f"sim_record: -o {a_file}: is a file; expected the path of a new recording directory"
    mine = tmp_path / "mine"
    mine.mkdir()
    line = one_line(run([sim, "-o", str(mine), *base]), "sim_record")
    assert "exists already" in line and "--force" in line
    line = one_line(run([sim, "-o", str(mine), "--force", *base]), "sim_record")
    assert "is not a recording (no metadata.yaml)" in line
    line = one_line(run([sim, "-o", "/proc/none/rec", *base]), "sim_record")
    assert line.startswith("sim_record: -o /proc/none/rec: cannot write")
    record = exe("lidar_driver", "record")
    assert one_line(run([record, "-o", str(a_file)]), "record") == \
        f"record: -o {a_file}: exists already (a file); expected the path of a new recording directory"
    assert one_line(run([record, "-o", str(mine)]), "record") == \
        f"record: -o {mine}: exists already (a directory); expected the path of a new recording directory"
    line = one_line(run([record, "-o", "/proc/none/rec"]), "record")
    assert line.startswith("record: -o /proc/none/rec: cannot create its parent directory")


@pytest.mark.ros
def test_nodes_refuse_what_they_would_ignore(bad_params: dict[str, Path]) -> None:
    detector = exe("leg_detector", "leg_detector_node")
    ros = ["--ros-args", "--params-file", str(TRIANGLE)]
    assert one_line(run([detector, *ros]), "leg_detector_node") == \
        "leg_detector_node: parameter sensor='' rejected: -p sensor:=<name> is required (one of sensors)"
    assert one_line(run([detector, *ros, "-p", "sensor:=lidar7", "-r", "__node:=lidar7_legs"]),
                    "leg_detector_node") == ("leg_detector_node [lidar7_legs]: parameter sensor='lidar7' rejected: "
                                             "not in sensors ['lidar1', 'lidar2', 'lidar3']")
    fusion = one_line(run([exe("gait_fusion", "gait_fusion_node"), *ros, "--params-file",
                           str(bad_params["stray_extrinsics"])]), "gait_fusion_node")
    assert fusion == ("gait_fusion_node: parameter extrinsics.lidar9: 'lidar9' is not in sensors "
                      "['lidar1', 'lidar2', 'lidar3'] (add it to sensors or remove its extrinsics) "
                      f"(set to [1.0, 2.0, 0.0] in {bad_params['stray_extrinsics']})")


def test_gait_graph_config_and_params(bad_params: dict[str, Path]) -> None:
    graph = exe("gait_fusion", "gait_graph")
    malformed = one_line(run([graph, str(bad_params["malformed"]), "--dry-run"]), "gait_graph")
    assert malformed.startswith(f"gait_graph: config {bad_params['malformed']}: not valid YAML at line 4")
    typed = one_line(run([graph, str(bad_params["wrong_type"]), "--dry-run"]), "gait_graph")
    assert typed == (f"gait_graph: config {bad_params['wrong_type']}: '/**' ros__parameters needs 'sensors': "
                     "a non-empty list of names, got 5")
    extra = one_line(run([graph, str(TRIANGLE), "--params", str(bad_params["malformed"]), "--dry-run"]), "gait_graph")
    assert extra.startswith(f"gait_graph: --params {bad_params['malformed']}: not valid YAML at line 4")
    stray = one_line(run([graph, str(TRIANGLE), "--params", str(bad_params["stray_extrinsics"]), "--dry-run"]),
                     "gait_graph")
    assert stray.startswith("gait_graph: extrinsics.lidar9: 'lidar9' is not in sensors")
    assert stray.endswith(f"(set in {bad_params['stray_extrinsics']})")
