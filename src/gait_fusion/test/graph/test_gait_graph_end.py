"""gait_graph ends by itself when a finite source ends (the fusion flushed, every
node stopped cleanly, exit 0), prints each step as it is released, and does not
start the source once a consumer has died."""
from __future__ import annotations

import io
import json
import re
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
import yaml

from gait_fusion.graph import NodeSpec, Supervisor

ROOT = Path(__file__).resolve().parents[4]
GRAPH = ROOT / "install" / "gait_fusion" / "lib" / "gait_fusion" / "gait_graph"
SHIPPED = ROOT / "data" / "sim" / "triangle_normal"
TRIANGLE = ROOT / "config" / "triangle.yaml"
GRAPH_TIMEOUT = 240.0
"""s: a subprocess bound, far above a 2x replay of the 10 s shipped walk (~20 s) on a loaded machine"""

CONSUMER = textwrap.dedent("""
    import signal, sys, time, pathlib
    marker = pathlib.Path(sys.argv[1])
    def stop(*_):
        marker.write_text("stopped")
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    print("consuming", flush=True)
    while True:
        time.sleep(0.05)
""")


def standin(tmp_path: Path, name: str, code: str) -> list[str]:
    path = tmp_path / f"{name}.py"
    path.write_text(code)
    return [sys.executable, str(path)]


def test_finished_source_stops_the_graph_cleanly_once_the_fusion_flushed(tmp_path: Path) -> None:
    """A source that exits 0 ends the graph: not before flush_wait, not before the
    fusion reports its final update, then every consumer gets SIGINT; exit 0."""
    consumer = standin(tmp_path, "consumer", CONSUMER) + [str(tmp_path / "consumer.stopped")]
    source = standin(tmp_path, "source", "print('played', flush=True)\n")
    flushed = threading.Event()
    out = io.StringIO()
    sup = Supervisor([NodeSpec("gait_fusion", consumer), NodeSpec("replay", source, source=True)], out=out,
                     grace=2.0, flush_wait=0.3, fusion_flushed=flushed.is_set)
    sup.start()
    ended = threading.Event()
    result: list[int] = []
    watcher = threading.Thread(target=lambda: (result.append(sup.watch()), ended.set()), daemon=True)
    watcher.start()
    # the source finished and flush_wait passed, but the fusion has not flushed: the graph stays up
    for _ in range(100):
        if "every source finished" in out.getvalue():
            break
        ended.wait(0.05)
    assert "every source finished" in out.getvalue(), out.getvalue()
    assert not ended.wait(1.0), out.getvalue()
    assert sup.procs["gait_fusion"].poll() is None
    flushed.set()
    assert ended.wait(30.0), out.getvalue()
    assert result == [0], out.getvalue()
    assert (tmp_path / "consumer.stopped").read_text() == "stopped"   # SIGINT, not SIGTERM/SIGKILL
    assert "SIGTERM" not in out.getvalue()


def test_source_not_started_after_a_consumer_died(tmp_path: Path) -> None:
    dying = standin(tmp_path, "dying", "import sys; print('bad parameter', flush=True); sys.exit(2)\n")
    source = standin(tmp_path, "source", "import pathlib, sys; pathlib.Path(sys.argv[1]).write_text('ran')\n") \
        + [str(tmp_path / "source.ran")]
    out = io.StringIO()
    sup = Supervisor([NodeSpec("gait_fusion", dying), NodeSpec("replay", source, source=True)], out=out)
    sup.start(before_source=lambda: sup.procs["gait_fusion"].wait(30))
    assert "replay" not in sup.procs
    assert sup.watch() == 1
    assert "gait_fusion died with exit code 2: bad parameter" in out.getvalue()
    assert not (tmp_path / "source.ran").exists()


@pytest.mark.ros
@pytest.mark.slow
def test_replay_graph_prints_steps_and_exits_zero_at_the_end() -> None:
    """The command of the README on the shipped recording ends by itself."""
    proc = subprocess.run([str(GRAPH), str(TRIANGLE), "--source", f"replay:{SHIPPED}", "--rate", "2"],
                          capture_output=True, text=True, timeout=GRAPH_TIMEOUT, stdin=subprocess.DEVNULL)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    assert "[gait_graph] replay finished" in log
    assert "[gait_graph] the fusion flushed" in log, log
    steps = re.findall(r"^\[gait_graph\] step (left|right)\s+t=(\S+) s", proc.stdout, re.M)
    reported = re.search(r"end of data: final update after \d+ observations .*?, (\d+) steps", log)
    assert reported is not None, log
    assert len(steps) == int(reported.group(1)), log
    truth = json.loads((SHIPPED / "truth.json").read_text())
    assert len(steps) == len(truth["contacts"]), log
    assert [side for side, _ in steps] == [c["side"] for c in truth["contacts"]], log
    assert float(steps[0][1]) == 0.0   # seconds from the first contact
    assert "Failed to publish log message to rosout" not in log
    assert "Traceback" not in log and "SIGTERM" not in log and "SIGKILL" not in log, log


@pytest.mark.ros
def test_invalid_node_parameter_stops_the_graph_with_one_line(tmp_path: Path) -> None:
    params = tmp_path / "bad_hop.yaml"
    params.write_text(yaml.safe_dump({"gait_fusion": {"ros__parameters": {"hop": -1.0}}}))
    proc = subprocess.run([str(GRAPH), str(TRIANGLE), "--source", f"replay:{SHIPPED}", "--params", str(params)],
                          capture_output=True, text=True, timeout=GRAPH_TIMEOUT, stdin=subprocess.DEVNULL)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 1, log
    assert "gait_fusion died with exit code 2" in log
    assert re.search(r"\[gait_fusion\] gait_fusion_node \[gait_fusion\]: parameter hop.*in " + re.escape(str(params)),
                     log), log
    assert "started replay" not in log
    assert "Traceback" not in log and "KeyboardInterrupt" not in log, log


def test_a_ctrl_c_while_the_graph_exits_by_itself_is_no_failure() -> None:
    """At the end of a replay the graph stops by itself; a caller's Ctrl-C racing that stop
    reached the interpreter's own exit, which restores the default SIGINT handler of every
    signal with a Python handler: exit -2 instead of 0 (test_e2e_calibrate, once in a fresh
    clone).  Once run_graph has returned, SIGINT is ignored: a SIGINT then leaves the exit code."""
    script = textwrap.dedent("""
        import os, signal, sys
        import gait_fusion.graph.cli as cli
        cli.run_graph = lambda opts, run_dir: 0          # the graph ran and stopped by itself
        code = cli.main(["config/triangle.yaml", "--source", "sim"])
        ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)              # the caller's Ctrl-C, during the exit
        print(ignored)
        sys.exit(code)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == "True", (run.returncode, run.stdout, run.stderr)
