"""Protocol-exact RPLIDAR emulator on a pseudo-terminal: device, packet encoder, process harness."""

from lidar_driver.rplidar.emulator.device import (
    LEGACY_DTHETA_Q3,
    MIN_BATCH,
    ULTRA_SOLVE_ROUNDS,
    EmulatedDevice,
    Packet,
    Scene,
    Truth,
    room_scene,
)
from lidar_driver.rplidar.emulator.encoder import (
    angle_to_q6,
    encode_dense_capsules,
    encode_legacy_capsules,
    encode_standard_nodes,
    encode_ultra_capsules,
    ultra_angle_offset_deg,
    ultra_sent_mm,
    varbitscale_encode,
)

__all__ = [
    "Scene",
    "ULTRA_SOLVE_ROUNDS",
    "MIN_BATCH",
    "LEGACY_DTHETA_Q3",
    "room_scene",
    "Truth",
    "Packet",
    "EmulatedDevice",
    "angle_to_q6",
    "encode_standard_nodes",
    "encode_legacy_capsules",
    "encode_dense_capsules",
    "varbitscale_encode",
    "encode_ultra_capsules",
    "ultra_sent_mm",
    "ultra_angle_offset_deg",
]
