"""Left/right labelling of the tracked person's legs."""

from leg_detector.sides.classifier import SideParams, Point, Track, SideClassifier

__all__ = ["SideParams", "Point", "Track", "SideClassifier"]
