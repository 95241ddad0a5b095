"""The calibration result as the project's ros__parameters YAML:

    /**:
      ros__parameters:
        reference_sensor: lidar1
        extrinsics:
          lidar1: [0.0, 0.0, 0.0]
          lidar2: [x, y, yaw]

which every node (``--params-file``) and offline tool
(``leg_detector.shared.config.load_yaml_params``) loads.  The file is written
atomically (temporary file + rename) so a failure never leaves half a file.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import yaml

from leg_detector.shared.config import load_yaml_params
from leg_detector.shared.frames import Pose2D
from leg_detector.shared.noise_model import NoiseModel


def write_extrinsics_yaml(path: str | Path, poses: Mapping[str, Pose2D], reference: str,
                          comment: str = "", range_bias: Mapping[str, float] | None = None,
                          noise: Mapping[str, NoiseModel] | None = None) -> Path:
    """A ros__parameters YAML for every node: reference_sensor, extrinsics.<s> = [x, y, yaw],
    when the calibration estimated it range_bias.<s> (m: what each sensor's ranges read
    too long), and each sensor's measured noise model noise.<s> = [k, R_phi deg, floor m];
    written atomically."""
    path = Path(path)
    params: dict = {"reference_sensor": reference,
                    "extrinsics": {s: [float(v) for v in p.as_list()] for s, p in poses.items()}}
    if range_bias:
        params["range_bias"] = {s: float(b) for s, b in range_bias.items()}
    if noise:
        params["noise"] = {s: [float(m.range_noise_per_m), float(m.angle_noise_deg), float(m.range_noise_floor)]
                           for s, m in noise.items()}
    doc = {"/**": {"ros__parameters": params}}
    text = "".join(f"# {line}\n" for line in comment.splitlines()) + yaml.safe_dump(doc, sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name, dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_extrinsics_yaml(path: str | Path) -> dict[str, Pose2D]:
    """extrinsics.<s> of a parameter YAML as poses."""
    params = load_yaml_params([path])
    return {k.split(".", 1)[1]: Pose2D.from_sequence(v) for k, v in params.items()
            if k.startswith("extrinsics.")}
