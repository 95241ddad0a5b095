"""Live fusion: sliding window, timeline, what the detectors publish."""

from gait_fusion.live.published import MIN_CONFIDENCE, as_received, received, received_times
from gait_fusion.live.sliding_window import SIDE_OF, STEP_CONTEXT, LegUpdate, LiveFusion, LiveUpdate, WindowConfig
from gait_fusion.live.timeline import BACKWARD_THRESHOLD, FORWARD_THRESHOLD, Admission, Timeline

__all__ = [
    "MIN_CONFIDENCE",
    "as_received",
    "received",
    "received_times",
    "SIDE_OF",
    "STEP_CONTEXT",
    "WindowConfig",
    "LegUpdate",
    "LiveUpdate",
    "LiveFusion",
    "BACKWARD_THRESHOLD",
    "FORWARD_THRESHOLD",
    "Admission",
    "Timeline",
]
