"""The offline pipeline and the gait_offline tool."""

from gait_fusion.offline.gait_offline import (
    NODE_NAME,
    SKIPPED_LISTED,
    Progress,
    ScanSource,
    fusion_config,
    main,
    parse_args,
    plot,
    write_outputs,
)
from gait_fusion.offline.pipeline import (
    BATCH_SCANS,
    SIDE_OF,
    FusionConfig,
    GaitResult,
    detect_all,
    detect_batch,
    detect_fused,
    detectors_for,
    fuse,
    gait_from_trajectories,
    run,
)

__all__ = [
    "NODE_NAME",
    "fusion_config",
    "Progress",
    "SKIPPED_LISTED",
    "ScanSource",
    "write_outputs",
    "plot",
    "parse_args",
    "main",
    "SIDE_OF",
    "FusionConfig",
    "GaitResult",
    "detectors_for",
    "BATCH_SCANS",
    "detect_batch",
    "detect_all",
    "detect_fused",
    "fuse",
    "gait_from_trajectories",
    "run",
]
