"""Left/right labelling of the tracked person's legs: the line of progression,
static clutter and fixtures, the identity tracks that carry the labels, and a new person's
legs traced back to where its track began."""

from leg_detector.sides.classifier import SideClassifier, SideParams, Track, lateral_llr
from leg_detector.sides.clutter import Fixtures, StaticClutter, on_static_pair
from leg_detector.sides.gait import GaitCheck
from leg_detector.sides.progression import Point, ProgressionLine
from leg_detector.sides.trace_back import trace_back

__all__ = ["SideClassifier", "SideParams", "Track", "lateral_llr", "StaticClutter", "Fixtures", "on_static_pair", "GaitCheck", "Point",
           "ProgressionLine", "trace_back"]
