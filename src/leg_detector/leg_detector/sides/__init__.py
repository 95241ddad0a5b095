"""Left/right labelling of the tracked person's legs: the line of progression,
static clutter and the identity tracks that carry the labels."""

from leg_detector.sides.classifier import SideClassifier, SideParams, Track, lateral_llr
from leg_detector.sides.clutter import StaticClutter, on_static_pair
from leg_detector.sides.gait import GaitCheck
from leg_detector.sides.progression import Point, ProgressionLine

__all__ = ["SideClassifier", "SideParams", "Track", "lateral_llr", "StaticClutter", "on_static_pair", "GaitCheck", "Point",
           "ProgressionLine"]
