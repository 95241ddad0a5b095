"""calibrate_bag's and calib_node's refusals read right and stay short: who saw a
position, the first few rejections named and the rest counted."""
from __future__ import annotations

import pytest

from multi_calib.observation import CalibrationError
from multi_calib.position_capture import REASONS_LISTED, RoundObject, _choose, assemble, listed, radius_hint


def test_position_seen_by_no_sensor_or_one() -> None:
    with pytest.raises(CalibrationError, match=r"^position 0 was seen by no sensor; a position needs at least two"):
        assemble(0, (0.0, 1.0), {"lidar1": "lidar1: no cylinder", "lidar2": "lidar2: no cylinder"})


def test_many_rejections_are_listed_then_counted() -> None:
    reasons = [f"object near ({k:.2f}, 0.00) m moved by 0.500 m (> max_spread 0.04 m): not stationary"
               for k in range(400)]
    verdict = _choose("lidar1", [], reasons, 120)
    assert isinstance(verdict, str)
    assert verdict.count("not stationary") == REASONS_LISTED
    assert verdict.endswith(f"and {400 - REASONS_LISTED} more)")
    assert len(verdict) < 500   # was every reason on one line: ~35 kB
    with pytest.raises(CalibrationError) as err:
        assemble(3, (0.0, 1.0), {f"lidar{k}": verdict for k in range(8)})
    assert len(str(err.value)) < 2000 and str(err.value).endswith("and 5 more")
    assert listed(["a", "b"]) == "a; b"


def test_radius_hint_only_when_the_objects_disagree_with_the_radius() -> None:
    objects = [RoundObject(s, 0.1 + 0.001 * k, 0.001, 0.0, 1.0) for k in range(5) for s in ("lidar1", "lidar2")]
    objects.append(RoundObject("lidar1", 0.045, 0.001, 0.0, 1.0))   # a pole, one sensor
    hint = radius_hint(objects, 0.05)
    assert hint is not None and "radius 0.102 m (episodes: lidar1 5, lidar2 5)" in hint
    assert "also 0.045 m (lidar1 1)" in hint and "cylinder_radius is 0.050 m" in hint
    assert radius_hint(objects, 0.10) is None   # what the data show is the given radius
    assert radius_hint([], 0.05) is None
