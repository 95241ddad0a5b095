"""Open a page in a real headless Chromium and read what a person sees
(test and bench support): the Chrome DevTools protocol over a pipe
(--remote-debugging-pipe: commands on fd 3, replies on fd 4, NUL-separated
JSON), the console messages and uncaught exceptions collected, the load
timed by the page's own Performance API after two animation frames (layout
and paint done)."""
from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run", "--no-default-browser-check", "--disable-extensions",
         "--disable-sync", "--mute-audio", "--remote-debugging-pipe")


def find_chromium() -> str | None:
    """The path of a Chromium executable on PATH, or None."""
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class PageView:
    """What the page showed."""

    console: list[dict[str, Any]] = field(default_factory=list)
    """console messages and log entries: level, text"""
    exceptions: list[str] = field(default_factory=list)
    load_ms: float = float("nan")
    """navigation start to two animation frames after the load event (the page's clock)"""
    wall_s: float = float("nan")
    """navigate command to the result (this process's clock)"""
    value: Any = None
    """the ``probe`` expression's JSON value"""
    failed_requests: list[str] = field(default_factory=list)

    @property
    def errors(self) -> list[str]:
        """Console errors, exceptions and failed requests."""
        return ([m["text"] for m in self.console if m["level"] in ("error", "assert")] + self.exceptions
                + self.failed_requests)


class _Pipe:
    def __init__(self, proc: subprocess.Popen, out_fd: int, in_fd: int) -> None:
        self.proc, self.out_fd, self.in_fd = proc, out_fd, in_fd
        self.buf = b""
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> int:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.out_fd, json.dumps(msg).encode() + b"\0")
        return self.next_id

    def read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("Chromium did not answer in time")
            ready, _, _ = select.select([self.in_fd], [], [], left)
            if ready:
                chunk = os.read(self.in_fd, 1 << 16)
                if not chunk:
                    raise RuntimeError(f"Chromium closed the pipe (exit code {self.proc.poll()})")
                self.buf += chunk
        line, self.buf = self.buf.split(b"\0", 1)
        return json.loads(line)

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict[str, Any]:
        i = self.send(method, params, session)
        deadline = time.monotonic() + timeout
        while True:
            msg = self.read(deadline)
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_event(self, method: str, timeout: float) -> dict[str, Any]:
        for k, e in enumerate(self.events):
            if e.get("method") == method:
                return self.events.pop(k)
        deadline = time.monotonic() + timeout
        while True:
            msg = self.read(deadline)
            if msg.get("method") == method:
                return msg
            self.events.append(msg)


SETTLE = ("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => "
          "r(performance.now()))))")


def view_page(page: Path, probe: str = "null", chromium: str | None = None, timeout: float = 60.0) -> PageView:
    """Load ``page`` (a local file) in headless Chromium; ``probe`` is a JS
    expression evaluated after the load (its JSON value is returned)."""
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium is not installed (apt-get install chromium; tools/setup.sh does it)")
    view = PageView()
    with tempfile.TemporaryDirectory(prefix="report_chromium_") as profile:
        cmd_r, cmd_w = os.pipe()
        res_r, res_w = os.pipe()
        # the child's ends above 9, so that setting its fds 3 and 4 cannot overwrite one of them
        low = (cmd_r, res_w)
        cmd_r, res_w = fcntl.fcntl(cmd_r, fcntl.F_DUPFD, 10), fcntl.fcntl(res_w, fcntl.F_DUPFD, 10)
        for fd in low:
            os.close(fd)
        # the child's fds 3 and 4, set by bash (multi-digit fds) after Popen has closed every other descriptor
        redirect = f'exec "$0" "$@" 3<&{cmd_r} 4>&{res_w} {cmd_r}<&- {res_w}>&-'
        proc = subprocess.Popen(["/bin/bash", "-c", redirect, exe, *FLAGS, f"--user-data-dir={profile}",
                                 "about:blank"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, pass_fds=(cmd_r, res_w))
        for fd in (cmd_r, res_w):
            os.close(fd)
        pipe = _Pipe(proc, cmd_w, res_r)
        try:
            target = pipe.call("Target.createTarget", {"url": "about:blank"}, timeout=timeout)["targetId"]
            sid = pipe.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                pipe.call(f"{domain}.enable", session=sid)
            t_wall = time.monotonic()
            pipe.call("Page.navigate", {"url": page.resolve().as_uri()}, session=sid, timeout=timeout)
            pipe.wait_event("Page.loadEventFired", timeout)
            pipe.call("Runtime.evaluate", {"expression": SETTLE, "awaitPromise": True}, session=sid)
            view.wall_s = time.monotonic() - t_wall
            view.load_ms = float(pipe.call("Runtime.evaluate", {"expression": "performance.now()",
                                                                "returnByValue": True}, session=sid)
                                 ["result"]["value"])
            got = pipe.call("Runtime.evaluate", {"expression": f"JSON.stringify({probe})", "returnByValue": True},
                            session=sid)
            if "exceptionDetails" in got:
                raise RuntimeError(f"probe failed: {got['exceptionDetails']}")
            view.value = json.loads(got["result"]["value"])
            for e in pipe.events:
                m, p = e.get("method"), e.get("params", {})
                if m == "Runtime.consoleAPICalled":
                    view.console.append({"level": p.get("type"), "text": " ".join(
                        str(a.get("value", a.get("description", ""))) for a in p.get("args", []))})
                elif m == "Log.entryAdded":
                    entry = p.get("entry", {})
                    view.console.append({"level": entry.get("level"), "text": entry.get("text", "")})
                elif m == "Runtime.exceptionThrown":
                    view.exceptions.append(str(p.get("exceptionDetails", {}).get("text")))
                elif m == "Network.loadingFailed":
                    view.failed_requests.append(f"request failed: {p.get('errorText')}")
                elif m == "Network.requestWillBeSent":
                    url = p.get("request", {}).get("url", "")
                    if not url.startswith(("file:", "data:", "about:")):
                        view.failed_requests.append(f"network request to {url}")
            try:
                pipe.call("Browser.close", timeout=5.0)
            except (RuntimeError, TimeoutError):
                pass
        finally:
            os.close(cmd_w)
            os.close(res_r)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return view
