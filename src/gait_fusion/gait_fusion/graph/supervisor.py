"""Runs the graph's child processes: starts them in order, prefixes their
output with the node name, watches their exits and stops them all together.

Ctrl-C (or SIGTERM) sends SIGINT to every child, waits, then escalates to
SIGTERM and SIGKILL; the drivers stop their motors on SIGINT.  A consumer that
exits with a non-zero code brings the graph down at once and the graph exits
non-zero naming it.  A source that ends with a non-zero code (a replay of a
damaged recording) first lets the consumers flush: the graph stays up
``flush_wait`` s (the fusion's ``idle_flush`` + FLUSH_MARGIN), then stops and
exits non-zero naming the source and its last output line (the reason).  A
source that finishes cleanly (a replay at its end) lets the consumers flush the
same way, until the fusion reports its end-of-data update, then the graph stops
and exits 0.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import IO

from gait_fusion.graph.plan import EPOCH_AT_SOURCE_START, NodeSpec

FLUSH_MARGIN = 2.0
"""s beyond the fusion's idle_flush for its final update to be published and delivered"""
DRAIN_LIMIT = 60.0
"""s beyond ``flush_wait`` after the sources ended: the fusion's final update comes
within this even when the detectors work off a backlog (at most 1000 scans each)"""
EPOCH_HOLD = 3600.0
"""s: the emulators start with scene time 0 this far ahead, so the walker stands
at its start until ``Supervisor.start_scene`` moves every emulator's clock (a
fixed lead of 5 s was cut short by a 6-8 s start-up under load)"""

class Supervisor:
    """Runs child processes, prefixes their output, stops them all together."""

    def __init__(self, specs: Sequence[NodeSpec], out: IO[str] = sys.stdout,
                 grace: float = 5.0, start_gap: float = 0.0, flush_wait: float = 1.0 + FLUSH_MARGIN,
                 fusion_flushed: Callable[[], bool] = lambda: True) -> None:
        self.specs, self.out, self.grace, self.start_gap = list(specs), out, grace, start_gap
        self.flush_wait = flush_wait
        self.fusion_flushed = fusion_flushed
        """True once the fusion's latest update is its end-of-data flush (or it made none)"""
        self.procs: dict[str, subprocess.Popen] = {}
        self.last_line: dict[str, str] = {}
        self.failure = ""
        """why the graph stopped with a non-zero code (empty on a clean stop)"""
        self.stop = threading.Event()
        self._lock = threading.Lock()
        self._readers: list[threading.Thread] = []
        self.scene_clocks: list[str] = []
        """the children that took the shared scene epoch (emulators): their stdin is a pipe"""

    def say(self, name: str, line: str) -> None:
        """One output line, prefixed ``[name]``."""
        with self._lock:
            self.out.write(f"[{name}] {line.rstrip()}\n")
            self.out.flush()

    def _pump(self, name: str, stream: IO[str]) -> None:
        for line in stream:
            self.say(name, line)
            if line.strip():
                self.last_line[name] = line.strip()

    def start(self, before_source: Callable[[], None] | None = None) -> None:
        """Start every child in order; ``before_source`` runs once before the first source."""
        epoch = ""
        for spec in self.specs:
            if spec.source and before_source is not None:
                before_source()
                before_source = None
            if spec.source and not epoch:
                epoch = f"{time.time() + EPOCH_HOLD:.6f}"
            clocked = EPOCH_AT_SOURCE_START in spec.command
            command = [epoch if a == EPOCH_AT_SOURCE_START else a for a in spec.command]
            if self.stop.is_set() or (spec.source and self._dead_consumer()):
                return   # watch() names the dead consumer; a source started now would only be interrupted
            env = {**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0", **spec.env}
            try:
                proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        stdin=subprocess.PIPE if clocked else subprocess.DEVNULL, text=True,
                                        env=env, start_new_session=True)
            except OSError as exc:
                raise RuntimeError(f"{spec.name}: cannot start {spec.command[0]}: {exc}") from exc
            self.procs[spec.name] = proc
            if clocked:
                self.scene_clocks.append(spec.name)
            reader = threading.Thread(target=self._pump, args=(spec.name, proc.stdout), daemon=True,
                                      name=f"pump-{spec.name}")
            reader.start()
            self._readers.append(reader)
            self.say("gait_graph", f"started {spec.name} (pid {proc.pid})")
            if self.start_gap:
                self.stop.wait(self.start_gap)

    def _dead_consumer(self) -> bool:
        sources = {s.name for s in self.specs if s.source}
        return any(p.poll() not in (None, 0) for n, p in self.procs.items() if n not in sources)

    def start_scene(self, epoch: float, why: str) -> None:
        """Move every emulator's scene clock: scene time 0 at ``epoch`` (unix s)."""
        for name in self.scene_clocks:
            stdin = self.procs[name].stdin
            try:
                if stdin is not None:
                    stdin.write(f"epoch {epoch:.6f}\n")
                    stdin.flush()
            except OSError:   # it died: watch() says so
                pass
        self.say("gait_graph", f"scene epoch {epoch:.6f} (unix s, shared by every emulator): {why}")

    def watch(self) -> int:
        """Until Ctrl-C, a child dies or every source has ended: 0 on a clean stop, 1
        when a node died (a source: after ``flush_wait`` s for the consumers' final flush).
        When every source has finished cleanly (a replay at its end), the graph stays up
        at least ``flush_wait`` s and until ``fusion_flushed()`` (at most DRAIN_LIMIT s
        more), then stops: exit 0."""
        finished: set[str] = set()
        sources = {s.name for s in self.specs if s.source}
        drain_until: float | None = None
        ended_at: float | None = None
        while not self.stop.wait(0.1):
            for name, proc in self.procs.items():
                code = proc.poll()
                if code is None or name in finished:
                    continue
                finished.add(name)
                if code == 0:
                    self.say("gait_graph", f"{name} finished")
                    continue
                why = self._exit_reason(name, code)
                if name in sources and drain_until is None:
                    self.failure = f"source {why}"
                    drain_until = time.monotonic() + self.flush_wait
                    self.say("gait_graph", f"source {why}; the consumers flush for {self.flush_wait:.1f} s, "
                                           "then the graph stops")
                    continue
                if name in sources:
                    continue
                self.failure = why
                self.say("gait_graph", f"{why}; stopping the graph")
                self.shutdown()
                return 1
            if drain_until is not None and time.monotonic() >= drain_until:
                self.say("gait_graph", f"stopping the graph after the flush: {self.failure}")
                self.shutdown()
                return 1
            if len(finished) == len(self.procs):
                break
            if drain_until is None and ended_at is None and sources and sources <= finished:
                ended_at = time.monotonic()
                self.say("gait_graph", f"every source finished; the consumers flush (at least "
                                       f"{self.flush_wait:.1f} s), then the graph stops")
            if ended_at is not None:
                waited = time.monotonic() - ended_at
                if waited >= self.flush_wait and self.fusion_flushed():
                    self.say("gait_graph", f"the fusion flushed {waited:.1f} s after the end of the source; "
                                           "stopping the graph")
                    break
                if waited >= self.flush_wait + DRAIN_LIMIT:
                    self.failure = (f"the fusion did not report its final update within "
                                    f"{self.flush_wait + DRAIN_LIMIT:.0f} s of the end of the source")
                    self.say("gait_graph", f"{self.failure}; stopping the graph")
                    break
        self.shutdown()
        return 1 if self.failure else 0

    def _exit_reason(self, name: str, code: int) -> str:
        """'<name> died with exit code N: <its last output line>' (its output read to the end)."""
        for reader in self._readers:
            if reader.name == f"pump-{name}":
                reader.join(timeout=1.0)
        last = self.last_line.get(name, "")
        return f"{name} died with exit code {code}" + (f": {last}" if last else "")

    def shutdown(self) -> None:
        """SIGINT to every running child, wait ``grace``, then SIGTERM, SIGKILL."""
        self.stop.set()
        for sig, wait in ((signal.SIGINT, self.grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            alive = [(n, p) for n, p in self.procs.items() if p.poll() is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                self.say("gait_graph", f"{sig.name} to {[n for n, _ in alive]}")
            for _, p in alive:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            for _, p in alive:
                try:
                    p.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for reader in self._readers:
            reader.join(timeout=1.0)
