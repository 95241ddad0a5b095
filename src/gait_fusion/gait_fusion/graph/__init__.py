"""gait_graph: starts and supervises the node graph for a configuration."""
from gait_fusion.graph.plan import (
    EPOCH_AT_SOURCE_START,
    SOURCES,
    NodeSpec,
    consumer_topics,
    emulator_scene,
    load_config,
    plan,
    sensors_of,
)
from gait_fusion.graph.readiness import start_scene_when_streaming, wait_for_scans, wait_for_subscribers
from gait_fusion.graph.supervisor import EPOCH_HOLD, FLUSH_MARGIN, Supervisor

__all__ = ["EPOCH_AT_SOURCE_START", "EPOCH_HOLD", "FLUSH_MARGIN", "SOURCES", "NodeSpec", "Supervisor",
           "consumer_topics", "emulator_scene", "load_config", "plan", "sensors_of",
           "start_scene_when_streaming", "wait_for_scans", "wait_for_subscribers"]
