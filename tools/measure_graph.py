"""CPU and memory of every node while the demo runs.

    python tools/measure_graph.py [--period 0.2] [-- demo arguments]

Starts tools/demo.py, samples /proc of every process below it (gait_graph and
each node it started, named by ``__node:=``) every ``period`` seconds and
prints, per node: CPU time, mean CPU load over its life (100 % = one core),
peak and mean resident memory (VmRSS).  Ends with the demo's exit code and
wall time.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
TICK = os.sysconf("SC_CLK_TCK")


@dataclass
class Sampled:
    name: str
    first: float
    last: float = 0.0
    cpu_s: float = 0.0
    rss_mb: list[float] = field(default_factory=list)


def children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            text = Path(f"/proc/{pid}/task/{task}/children").read_text()
            out += [int(c) for c in text.split()]
    except OSError:
        pass
    return out


def descendants(pid: int) -> list[int]:
    todo, seen = [pid], []
    while todo:
        p = todo.pop()
        for c in children(p):
            seen.append(c)
            todo.append(c)
    return seen


def node_name(pid: int) -> str:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    args = [a.decode(errors="replace") for a in argv if a]
    for a in args:
        if a.startswith("__node:="):
            return a.split(":=", 1)[1]
    return Path(args[1] if len(args) > 1 and args[0].endswith(("python", "python3")) else args[0]).name \
        if args else "?"


def sample(pid: int) -> tuple[float, float] | None:
    """(CPU seconds user+system, RSS in MB) of one process, None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICK
    rss = next((int(line.split()[1]) / 1024 for line in status.splitlines() if line.startswith("VmRSS:")), 0.0)
    return cpu, rss


def table(rows: dict[int, Sampled]) -> str:
    head = f"{'node':16s} {'pid':>7s} {'life (s)':>9s} {'CPU (s)':>8s} {'CPU (%)':>8s} {'RSS peak (MB)':>14s} " \
           f"{'RSS mean (MB)':>14s}"
    lines = [head, "-" * len(head)]
    total_cpu = total_rss = 0.0
    for pid, s in sorted(rows.items(), key=lambda kv: kv[1].first):
        life = max(s.last - s.first, 1e-9)
        peak = max(s.rss_mb, default=0.0)
        total_cpu += s.cpu_s
        total_rss += peak
        lines.append(f"{s.name:16s} {pid:7d} {life:9.1f} {s.cpu_s:8.2f} {100 * s.cpu_s / life:8.1f} {peak:14.1f} "
                     f"{sum(s.rss_mb) / max(len(s.rss_mb), 1):14.1f}")
    lines.append(f"{'all':16s} {'':7s} {'':9s} {total_cpu:8.2f} {'':8s} {total_rss:14.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--period", type=float, default=0.2, help="sampling period (s)")
    p.add_argument("demo_args", nargs="*", help="arguments for tools/demo.py (after --)")
    args = p.parse_args(argv)
    if not args.period > 0:
        print("--period must be > 0", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    demo = subprocess.Popen([sys.executable, str(TOOLS / "demo.py"), *args.demo_args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rows: dict[int, Sampled] = {}
    while demo.poll() is None:
        now = time.monotonic()
        for pid in [demo.pid, *descendants(demo.pid)]:
            got = sample(pid)
            if got is None:
                continue
            s = rows.setdefault(pid, Sampled(node_name(pid) if pid != demo.pid else "demo (listener)", now))
            s.last, s.cpu_s = now, got[0]
            s.rss_mb.append(got[1])
        time.sleep(args.period)
    out, _ = demo.communicate()
    wall = time.monotonic() - t0
    print(out.rstrip())
    print(f"\nper node during the demo (sampled every {args.period} s from /proc; CPU % of one core over the "
          f"process's life):")
    print(table(rows))
    print(f"\ndemo exit code {demo.returncode}, wall time {wall:.1f} s")
    return demo.returncode


if __name__ == "__main__":
    sys.exit(main())
