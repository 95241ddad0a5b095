"""gait_graph: the plan built from the real config files, and the supervisor
run for real on small stand-in executables (the full graph is integrated by
the lead): prefixed logs, Ctrl-C stops every child, a dead child gives a
non-zero exit naming it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from gait_fusion.graph import NodeSpec, emulator_scene, plan

ROOT = Path(__file__).resolve().parents[4]
GRAPH = ROOT / "install/gait_fusion/lib/gait_fusion/gait_graph"


def fake_exe(pkg: str, exe: str) -> str:
    return f"/bin/{pkg}/{exe}"


def settings_of(specs: list[NodeSpec]) -> dict:
    """gait_graph's own per-node values: the last parameter file of every node."""
    cmd = specs[0].command
    return yaml.safe_load(Path(cmd[cmd.index("-r") - 1]).read_text())


@pytest.mark.parametrize("layout", ["triangle", "line"])
def test_plan_for_each_source(layout: str, tmp_path: Path) -> None:
    cfg = ROOT / "config" / f"{layout}.yaml"
    sensors = ["lidar1", "lidar2", "lidar3"]
    sim = plan(cfg, "sim", calib=True, rate=2.0, resolve=fake_exe, run_dir=tmp_path / "sim")
    names = [s.name for s in sim]
    assert names == [f"{s}_legs" for s in sensors] + ["gait_fusion", "multi_calib", "sim_lidar"]
    settings_file = str(tmp_path / "sim" / "gait_graph_settings.yaml")
    for spec in sim:
        i = spec.command.index("--ros-args")
        assert spec.command[i:] == ["--ros-args", "--params-file", str(cfg), "--params-file", settings_file,
                                    "-r", f"__node:={spec.name}"]
    settings = settings_of(sim)
    assert settings["lidar2_legs"]["ros__parameters"] == {"sensor": "lidar2"}
    assert settings["sim_lidar"]["ros__parameters"] == {"rate": 2.0, "publish_clock": True}
    emu = plan(cfg, "emulator", resolve=fake_exe, run_dir=tmp_path / "emu")
    assert [s.name for s in emu][4:] == [f"{s}_driver" for s in sensors] + [f"{s}_emulator" for s in sensors]
    link = str(tmp_path / "emu" / "lidar2.pty")
    assert settings_of(emu)["lidar2_driver"]["ros__parameters"] == {
        "frame_id": "lidar2", "topic_name": "/lidar2/scan", "serial_port": link}
    assert emu[8].command[1:5] == ["--link", link, "--scene", f"sim:{layout}:walk:normal:0:lidar2"]
    serial = plan(cfg, "serial", resolve=fake_exe, run_dir=tmp_path / "serial")
    assert [s.name for s in serial][4:] == [f"{s}_driver" for s in sensors]
    # the config's serial ports stay: gait_graph sets only frame and topic
    assert settings_of(serial)["lidar3_driver"]["ros__parameters"] == {"frame_id": "lidar3",
                                                                       "topic_name": "/lidar3/scan"}
    rep = plan(cfg, f"replay:{cfg}", rate=5.0, resolve=fake_exe, run_dir=tmp_path / "rep")
    assert rep[-1].name == "replay" and rep[-1].command[1:4] == [str(cfg), "--rate", "5.0"]
    # the replay waits until its own publishers matched a detector on every scan topic
    cmd = rep[-1].command
    assert cmd[cmd.index("--wait-subscribers") + 1] == "30.0" and cmd[cmd.index("--min-subscribers") + 1] == "1"
    # --record: a recorder among the consumers; the replay waits for it on every scan topic
    rec = plan(cfg, f"replay:{cfg}", resolve=fake_exe, run_dir=tmp_path / "rec", record=tmp_path / "bag",
               ready_timeout=12.0)
    names = [s.name for s in rec]
    assert names.index("record") < names.index("replay")
    assert rec[names.index("record")].command[1:3] == ["-o", str(tmp_path / "bag")]
    cmd = rec[-1].command
    assert cmd[cmd.index("--wait-subscribers") + 1] == "12.0" and cmd[cmd.index("--min-subscribers") + 1] == "2"


def test_extra_params_files_come_after_the_config(tmp_path: Path) -> None:
    cfg = ROOT / "config" / "triangle.yaml"
    extr = tmp_path / "extrinsics.yaml"
    extr.write_text("/**:\n  ros__parameters:\n    extrinsics:\n      lidar2: [2.5, 3.0, -2.1]\n")
    specs = plan(cfg, "sim", resolve=fake_exe, run_dir=tmp_path, params=[extr])
    for spec in specs:
        files = [spec.command[i + 1] for i, a in enumerate(spec.command) if a == "--params-file"]
        assert files == [str(cfg), str(extr), str(tmp_path / "gait_graph_settings.yaml")]
    bad = tmp_path / "bad.yaml"
    bad.write_text("extrinsics: [1, 2]\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        plan(cfg, "sim", resolve=fake_exe, run_dir=tmp_path, params=[bad])
    with pytest.raises(ValueError, match="--params"):
        plan(cfg, "sim", resolve=fake_exe, run_dir=tmp_path, params=[tmp_path / "missing.yaml"])


def test_emulator_scene_follows_the_sim_lidar_section(tmp_path: Path) -> None:
    config = {"/**": {"ros__parameters": {"sensors": ["a"]}},
              "sim_lidar": {"ros__parameters": {"layout": "line", "speed": "fast", "seed": 3}}}
    assert emulator_scene(config, "a") == "sim:line:walk:fast:3:a"
    assert emulator_scene({"/**": config["/**"]}, "a") == "sim:triangle:walk:normal:0:a"
    with pytest.raises(ValueError, match="plain word"):
        emulator_scene({"sim_lidar": {"ros__parameters": {"layout": "a:b"}}}, "a")


def test_plan_rejects_bad_input(tmp_path: Path) -> None:
    cfg = ROOT / "config" / "triangle.yaml"
    with pytest.raises(ValueError, match="choose one of"):
        plan(cfg, "usb", resolve=fake_exe)
    with pytest.raises(ValueError, match="does not exist"):
        plan(cfg, "replay:/no/such/bag", resolve=fake_exe)
    with pytest.raises(ValueError, match="must be > 0"):
        plan(cfg, "sim", rate=0.0, resolve=fake_exe)
    with pytest.raises(ValueError, match="exists already"):
        plan(cfg, "sim", resolve=fake_exe, record=tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text("foo: 1\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        plan(bad, "sim", resolve=fake_exe)


STANDIN = textwrap.dedent("""
    import signal, sys, time, pathlib
    name, mode, marker = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
    def stop(*_):
        marker.joinpath(name).write_text("stopped")   # stands in for "motor stopped"
        print(f"{name} stopping", flush=True)
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    if mode == "stubborn":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(f"hello from {name}", flush=True)
    if mode == "die":
        time.sleep(0.5)
        sys.exit(3)
    while True:
        time.sleep(0.05)
""")


def run_graph(tmp_path: Path, modes: dict[str, str], interrupt: bool) -> tuple[int, str, float]:
    """gait_graph's Supervisor in a subprocess on stand-ins; Ctrl-C = SIGINT to it."""
    standin = tmp_path / "standin.py"
    standin.write_text(STANDIN)
    specs = [NodeSpec(n, [sys.executable, str(standin), n, m, str(tmp_path)]) for n, m in modes.items()]
    driver = tmp_path / "driver.py"
    driver.write_text(textwrap.dedent(f"""
        import signal, sys
        from gait_fusion.graph import NodeSpec, Supervisor
        specs = [NodeSpec(n, c) for n, c in {[(s.name, s.command) for s in specs]!r}]
        sup = Supervisor(specs, grace=1.0)
        signal.signal(signal.SIGINT, lambda *_: sup.stop.set())
        sup.start()
        print("ALL STARTED", flush=True)
        sys.exit(sup.watch())
    """))
    proc = subprocess.Popen([sys.executable, str(driver)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=os.environ.copy())
    lines: list[str] = []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        if "ALL STARTED" in line:
            break
    if interrupt:
        wanted = {f"[{n}] hello from {n}\n" for n in modes}
        for line in proc.stdout:  # wait (event, not time) until every child is up
            lines.append(line)
            if wanted <= set(lines):
                break
        proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    out, _ = proc.communicate(timeout=60)
    return proc.returncode, "".join(lines) + out, time.monotonic() - t0


def test_ctrl_c_stops_every_child(tmp_path: Path) -> None:
    code, log, _ = run_graph(tmp_path, {"lidar1_driver": "run", "lidar1_legs": "run", "gait_fusion": "run"},
                             interrupt=True)
    assert code == 0, log
    for name in ("lidar1_driver", "lidar1_legs", "gait_fusion"):
        assert f"[{name}] hello from {name}" in log  # prefixed output
        assert (tmp_path / name).read_text() == "stopped"  # SIGINT handled: clean stop


def test_stubborn_child_is_escalated(tmp_path: Path) -> None:
    code, log, _ = run_graph(tmp_path, {"polite": "run", "stubborn": "stubborn"}, interrupt=True)
    assert code == 0, log
    assert "SIGTERM to ['stubborn']" in log
    assert (tmp_path / "polite").exists() and not (tmp_path / "stubborn").exists()


def test_dead_child_gives_nonzero_exit_naming_it(tmp_path: Path) -> None:
    code, log, _ = run_graph(tmp_path, {"lidar2_driver": "die", "gait_fusion": "run"}, interrupt=False)
    assert code == 1
    assert "lidar2_driver died with exit code 3" in log
    assert (tmp_path / "gait_fusion").read_text() == "stopped"  # the others were stopped cleanly


def test_console_script_dry_run_and_errors(tmp_path: Path) -> None:
    ok = subprocess.run([str(GRAPH), str(ROOT / "config/triangle.yaml"), "--dry-run", "--calib"],
                        capture_output=True, text=True, timeout=30)
    assert ok.returncode == 0, ok.stderr
    assert "lidar1_legs:" in ok.stdout and "multi_calib:" in ok.stdout and "sim_lidar:" in ok.stdout
    temporary = ok.stdout.split("# ", 1)[1].split(":\n", 1)[0]
    assert temporary.endswith("gait_graph_settings.yaml") and not Path(temporary).exists()  # removed at exit
    kept = subprocess.run([str(GRAPH), str(ROOT / "config/triangle.yaml"), "--dry-run", "--source", "emulator",
                           "--run-dir", str(tmp_path)], capture_output=True, text=True, timeout=30)
    assert kept.returncode == 0, kept.stderr
    settings = yaml.safe_load((tmp_path / "gait_graph_settings.yaml").read_text())
    assert settings["lidar1_driver"]["ros__parameters"]["serial_port"] == str(tmp_path / "lidar1.pty")
    bad = subprocess.run([str(GRAPH), str(ROOT / "config/triangle.yaml"), "--source", "replay:/nope"],
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "does not exist" in bad.stderr


def test_emulators_get_one_shared_epoch_at_source_start(tmp_path: Path) -> None:
    """Every emulator's ``--epoch`` is the one wall time chosen when the sources
    start (+ EPOCH_HOLD: the walker stands), so the sensors stream one scene clock;
    ``start_scene`` then tells every emulator (its stdin) one new epoch, and only
    them; the walker leaves at the scene's end; ``truth_logs`` gives each its truth
    log in the run folder."""
    import io
    import sys
    import time

    from gait_fusion.graph import EPOCH_AT_SOURCE_START, EPOCH_HOLD, Supervisor
    cfg = ROOT / "config" / "triangle.yaml"
    emu = [s for s in plan(cfg, "emulator", resolve=fake_exe, run_dir=tmp_path, truth_logs=True)
           if s.name.endswith("_emulator")]
    for s in emu:
        sensor = s.name.split("_")[0]
        args = s.command[1:s.command.index("--ros-args")]
        assert args[args.index("--epoch") + 1] == EPOCH_AT_SOURCE_START
        assert args[args.index("--after-scene") + 1] == "empty"
        assert args[args.index("--truth-log") + 1] == str(tmp_path / f"{sensor}.truth")
    echo = [sys.executable, "-c", "import sys; print('argv', *sys.argv[1:], flush=True)"]
    emulator = [sys.executable, "-c", "import sys; print('argv', *sys.argv[1:], flush=True); "
                                      "print('told', sys.stdin.readline().strip())"]
    specs = [NodeSpec("consumer", echo + ["x"]),
             *(NodeSpec(f"e{k}", emulator + ["--epoch", EPOCH_AT_SOURCE_START], source=True) for k in range(3))]
    out = io.StringIO()
    sup = Supervisor(specs, out=out)
    before = time.time()
    sup.start()
    after = time.time()
    assert sup.scene_clocks == ["e0", "e1", "e2"]
    sup.start_scene(1234.5, "test")
    assert sup.watch() == 0
    epochs = [float(line.split("--epoch ")[1]) for line in out.getvalue().splitlines() if "argv --epoch" in line]
    assert len(epochs) == 3 and len(set(epochs)) == 1, out.getvalue()
    assert before + EPOCH_HOLD <= epochs[0] <= after + EPOCH_HOLD
    assert out.getvalue().count("told epoch 1234.500000") == 3, out.getvalue()
    assert "argv x" in out.getvalue()   # a consumer's arguments are left alone
