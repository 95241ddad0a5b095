"""Run ``gait_graph`` as a child process and follow it from outside: its node
pids, its log (kept, not printed), the end of its source, its exit.  Used by
the demo, tools/measure_graph.py and the end-to-end tests."""
from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import threading
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GAIT_GRAPH = ROOT / "install" / "gait_fusion" / "lib" / "gait_fusion" / "gait_graph"
STARTED = re.compile(r"^\[gait_graph\] started (\S+) \(pid (\d+)\)")
FINISHED = re.compile(r"^\[gait_graph\] (\S+) finished")
DIED = re.compile(r"^\[gait_graph\] (\S+) died with exit code (-?\d+)")


def lib_exe(package: str, name: str) -> Path:
    """install/<pkg>/lib/<pkg>/<exe>: what ``ros2 run <pkg> <exe>`` runs."""
    return ROOT / "install" / package / "lib" / package / name


def ensure_domain() -> int:
    """The ROS_DOMAIN_ID to use: the caller's, else a random one (exported for the children)."""
    if "ROS_DOMAIN_ID" not in os.environ:
        os.environ["ROS_DOMAIN_ID"] = str(random.randint(100, 200))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return int(os.environ["ROS_DOMAIN_ID"])


class GraphProcess:
    """``gait_graph <config> --source <source> [extra]`` with its output parsed line by line."""

    def __init__(self, config: Path, source: str, extra: Sequence[str] = (), log: Path | None = None) -> None:
        if not GAIT_GRAPH.exists():
            raise RuntimeError(f"{GAIT_GRAPH} is missing: run make setup first")
        self.command = [str(GAIT_GRAPH), str(config), "--source", source, "--grace", "3", *extra]
        self.pids: dict[str, int] = {}
        self.finished: set[str] = set()
        self.died: dict[str, int] = {}
        self.lines: list[str] = []
        self.changed = threading.Condition()
        self._log = open(log, "w", encoding="utf-8") if log else None
        self.proc = subprocess.Popen(self.command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, start_new_session=True,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self.changed:
                self.lines.append(line.rstrip("\n"))
                if self._log:
                    self._log.write(line)
                    self._log.flush()
                if m := STARTED.match(line):
                    self.pids[m.group(1)] = int(m.group(2))
                elif m := FINISHED.match(line):
                    self.finished.add(m.group(1))
                elif m := DIED.match(line):
                    self.died[m.group(1)] = int(m.group(2))
                self.changed.notify_all()
        with self.changed:
            self.changed.notify_all()

    def running(self) -> bool:
        return self.proc.poll() is None

    def failure(self) -> str | None:
        """Why the graph failed, or None while it is healthy."""
        if self.died:
            return "; ".join(f"{n} died with exit code {c}" for n, c in self.died.items())
        code = self.proc.poll()
        if code not in (None, 0):
            return f"gait_graph exited with code {code}"
        return None

    def tail(self, n: int = 25) -> str:
        """The last lines of the log, of the nodes that died when some did."""
        with self.changed:
            dead = tuple(f"[{name}]" for name in self.died)
            lines = [ln for ln in self.lines if ln.startswith(dead)] if dead else self.lines
            return "\n".join(lines[-n:])

    def stop(self, timeout: float = 20.0) -> int:
        """Ctrl-C to gait_graph (it stops every node); its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            code = self.proc.wait()
        self._reader.join(timeout=5.0)
        if self._log:
            self._log.close()
            self._log = None
        return code
