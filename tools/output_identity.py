#!/usr/bin/env python3
"""Fingerprint of the offline outputs: gait_offline and calibrate_bag over the
shipped recording, simulated walks and calibration sessions (fixed seeds).

Prints one sha256 per output file (report.html, which carries its writing time
and the commit, is left out; summary.json is hashed without its software and
input records) and a total (inputs and outputs live in a fixed
folder, since calibrate_bag writes the input's path into its YAML); two trees give the same total
exactly when every output is byte-identical.  Run it before and after a change
that must not alter results:

    python tools/output_identity.py > before.txt   # on the old commit
    python tools/output_identity.py > after.txt    # on the new one
    diff before.txt after.txt
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def exe(pkg: str, name: str) -> str:
    return str(ROOT / "install" / pkg / "lib" / pkg / name)


def run(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode not in (0, 1):
        sys.exit(f"output_identity: {' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()[-400:]}")


VOLATILE_FILES = {"report.html"}
"""Outputs that carry the time they were written and the commit (the report's footer)."""
VOLATILE_KEYS = ("software", "input")
"""summary.json keys that name the commit, the machine's paths and the input's metadata bytes."""


def digest(path: Path) -> str:
    """sha256 of an output; summary.json without its VOLATILE_KEYS (canonical JSON)."""
    data = path.read_bytes()
    if path.name == "summary.json":
        doc = json.loads(data)
        data = json.dumps({k: v for k, v in doc.items() if k not in VOLATILE_KEYS}, sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()[:16]


def cases(work: Path) -> list[tuple[str, list[str], Path]]:
    """(name, command, output path) per case; simulated inputs are made first."""
    out: list[tuple[str, list[str], Path]] = []
    shipped = ROOT / "data" / "sim" / "triangle_normal"
    tri = str(ROOT / "config" / "triangle.yaml")
    line = str(ROOT / "config" / "line.yaml")
    out.append(("shipped", [exe("gait_fusion", "gait_offline"), str(shipped), "--params", tri, "-o"], work / "o_shipped"))
    for layout, speed, seed, cfg in (("triangle", "slow", "3", tri), ("line", "fast", "5", line)):
        rec = work / f"walk_{layout}_{speed}"
        run([exe("lidar_driver", "sim_record"), "--layout", layout, "--speed", speed, "--seed", seed, "--no-plot", "-o", str(rec)])
        out.append((rec.name, [exe("gait_fusion", "gait_offline"), str(rec), "--params", cfg, "-o"], work / f"o_{rec.name}"))
    for layout, seed, cfg in (("triangle", "1", tri), ("line", "2", line)):
        rec = work / f"calib_{layout}"
        run([exe("lidar_driver", "sim_record"), "--layout", layout, "--kind", "calib", "--seed", seed, "--no-plot", "-o", str(rec)])
        out.append((rec.name, [exe("multi_calib", "calibrate_bag"), str(rec), "--params", cfg, "-o"], work / f"o_{rec.name}.yaml"))
    return out


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    total = hashlib.sha256()
    work = Path(tempfile.gettempdir()) / "gait_output_identity"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        for name, cmd, target in cases(work):
            run(cmd + [str(target)])
            files = sorted(p for p in ([target] if target.is_file() else target.rglob("*"))
                           if p.is_file() and p.name not in VOLATILE_FILES)
            for f in files:
                line = f"{name}/{f.relative_to(target.parent if target.is_file() else target)} {digest(f)}"
                print(line)
                total.update(line.encode())
            if not files:
                print(f"{name} (no output)")
                total.update(f"{name} none".encode())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"total {total.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
