"""run_node's end: a FinishingNode's own finish() runs unbounded, then rclpy's teardown
and the process exit are bounded (node_stop.TeardownBound): a teardown that does
not return ends the process within the limit with one line, a teardown stuck in C
with the interpreter lock held within the limit plus HELD_LOCK_MARGIN; a caller
that goes on after run_node returns is not cut short."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from lidar_driver.node_stop import HELD_LOCK_MARGIN, TEARDOWN_LIMIT

NODE = textwrap.dedent("""
    import ctypes, os, signal, sys, time
    from lidar_driver.node_runtime import FinishingNode, run_node

    MODE = sys.argv[1]

    class Stuck(FinishingNode):
        def __init__(self):
            super().__init__("stuck_teardown")
            self.create_timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT))
            self.finished = False

        def finish(self):
            if self.finished:
                return
            self.finished = True
            time.sleep(1.5 * {limit})   # the node's own work: not bounded
            print("finished", flush=True)

        def destroy_node(self):
            super().destroy_node()
            if MODE == "hang":
                time.sleep(600)
            elif MODE == "hold":
                ctypes.PyDLL(None).sleep(600)   # a C call that keeps the interpreter lock

    code = run_node(Stuck, ["stuck"])
    if MODE == "clean":
        time.sleep(2.0 * {limit})
        print("alive after run_node", flush=True)
    raise SystemExit(code)
""").format(limit=TEARDOWN_LIMIT)


def run(tmp_path: Path, mode: str) -> tuple[subprocess.CompletedProcess[str], float]:
    script = tmp_path / "stuck.py"
    script.write_text(NODE)
    env = dict(os.environ, TMPDIR=str(tmp_path))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, str(script), mode], capture_output=True, text=True, timeout=120,
                          env=env, stdin=subprocess.DEVNULL)
    return proc, time.monotonic() - t0


@pytest.mark.ros
def test_a_teardown_that_does_not_return_ends_the_process_with_one_line(tmp_path: Path) -> None:
    proc, took = run(tmp_path, "hang")
    assert proc.returncode == 0, proc.stderr
    assert "finished" in proc.stdout   # finish() ran to its end, beyond the limit
    line = re.search(r"^stuck: the middleware's teardown did not end within [\d.]+ s; exiting "
                     r"\(thread stacks in (\S+)\)$", proc.stderr, re.M)
    assert line is not None, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "destroy_node" in Path(line.group(1)).read_text()   # where it was stuck
    assert took < 1.5 * TEARDOWN_LIMIT + TEARDOWN_LIMIT + 20.0


@pytest.mark.ros
def test_a_teardown_holding_the_interpreter_lock_ends_too(tmp_path: Path) -> None:
    proc, took = run(tmp_path, "hold")
    assert proc.returncode == 1, proc.stderr
    assert "finished" in proc.stdout
    assert "Timeout" in proc.stderr and "destroy_node" in proc.stderr   # faulthandler's stacks
    assert took < 1.5 * TEARDOWN_LIMIT + TEARDOWN_LIMIT + HELD_LOCK_MARGIN + 20.0


@pytest.mark.ros
def test_a_clean_teardown_leaves_the_caller_running(tmp_path: Path) -> None:
    proc, _ = run(tmp_path, "clean")
    assert proc.returncode == 0, proc.stderr
    assert "alive after run_node" in proc.stdout
    assert "did not end" not in proc.stderr and "Timeout" not in proc.stderr
