"""RPLIDAR model profiles: baud rates, scan modes, sample periods, motor control.

Values from ``shared/reference/rplidar-protocol.md`` §1.10-1.11 (device-reported
mode tables, SDK native baud rates and motor-control selection).  The driver
always enumerates modes from the device; these profiles are what the
emulator answers and the defaults the driver assumes before it knows better.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from lidar_driver.rplidar.protocol import AnswerType, DeviceInfo, ScanMode


class MotorControl(str, Enum):
    """How a model's motor is started and stopped: DTR line, PWM command or RPM command."""
    DTR = "dtr"        # A1 (and boards without the accessory flag): DTR asserted = stop
    PWM = "pwm"        # A2/A3 with accessory board: SET_MOTOR_PWM 0xF0
    RPM = "rpm"        # S/T/M series: HQ_MOTOR_SPEED_CTRL 0xA8


@dataclass(frozen=True)
class ModelProfile:
    """One RPLIDAR model as the driver and emulator see it: ids, native baud rate, motor control, scan modes."""
    name: str
    model: int
    firmware: int
    hardware: int
    baudrate: int
    motor: MotorControl
    modes: tuple[ScanMode, ...]
    typical_mode: int
    nominal_rpm: int = 600
    pwm_per_rpm: float = 660 / 600
    conf_commands: bool = True   # answers GET_LIDAR_CONF (firmware >= 1.24)

    def mode_named(self, name: str) -> ScanMode | None:
        """The scan mode called ``name`` (case-insensitive), or None."""
        return next((m for m in self.modes if m.name.lower() == name.lower()), None)


def _modes(max_m: float, *spec: tuple[str, int, float]) -> tuple[ScanMode, ...]:
    return tuple(ScanMode(i, n, us, max_m, t) for i, (n, t, us) in enumerate(spec))


STD, EXP, ULT, DEN = (AnswerType.MEASUREMENT, AnswerType.CAPSULED,
                      AnswerType.ULTRA_CAPSULED, AnswerType.DENSE_CAPSULED)

PROFILES: dict[str, ModelProfile] = {
    "A1": ModelProfile("A1", 0x18, 0x011D, 7, 115200, MotorControl.DTR,
                       _modes(12.0, ("Standard", STD, 508), ("Express", EXP, 254), ("Boost", ULT, 127),
                              ("Sensitivity", ULT, 127), ("Stability", ULT, 201)), 3),
    "A2": ModelProfile("A2", 0x28, 0x011B, 5, 115200, MotorControl.PWM,
                       _modes(12.0, ("Standard", STD, 500), ("Express", EXP, 250), ("Boost", ULT, 125),
                              ("Sensitivity", ULT, 125), ("Stability", ULT, 200)), 3),
    "A3": ModelProfile("A3", 0x31, 0x011D, 6, 256000, MotorControl.PWM,
                       _modes(25.0, ("Standard", STD, 250), ("Express", EXP, 126.5), ("Boost", ULT, 63),
                              ("Sensitivity", ULT, 63), ("Stability", ULT, 100)), 3),
    "S2": ModelProfile("S2", 0x71, 0x0102, 18, 1000000, MotorControl.RPM,
                       _modes(30.0, ("Standard", STD, 100), ("DenseBoost", DEN, 31.25)), 1),
    # older firmware (< 1.24): no GET_LIDAR_CONF; modes from GET_SAMPLERATE, legacy EXPRESS
    "A2-legacy": ModelProfile("A2-legacy", 0x28, 0x0114, 5, 115200, MotorControl.PWM,
                              _modes(12.0, ("Standard", STD, 500), ("Express", EXP, 250)), 1,
                              conf_commands=False),
    "C1": ModelProfile("C1", 0x41, 0x0101, 18, 460800, MotorControl.DTR,
                       _modes(12.0, ("Standard", STD, 200), ("DenseBoost", DEN, 200)), 0),
}

KNOWN_BAUDRATES = (115200, 256000, 460800, 1000000)


def native_baudrate(info: DeviceInfo) -> int:
    """SDK rule (``_getNativeBaudRate``), with A1/A2M8 at 115200."""
    major = info.major
    if 1 <= major <= 3:
        if major == 1 or info.model == 0x28:
            return 115200
        return 256000 if info.hardware >= 6 else 115200
    if major == 4:
        return 460800
    if major == 6:
        return 256000
    if major in (7, 8):
        return 460800 if info.model == 0x82 else 1000000
    return 1000000


def motor_control(info: DeviceInfo, acc_board_pwm: bool) -> MotorControl:
    """SDK ``checkMotorCtrlSupport``: RPM for major >= 6, PWM if the accessory
    board says so (major 2..5), otherwise DTR."""
    if info.major >= 6:
        return MotorControl.RPM
    if 2 <= info.major <= 5 and acc_board_pwm:
        return MotorControl.PWM
    return MotorControl.DTR


def supports_conf_commands(info: DeviceInfo) -> bool:
    """GET_LIDAR_CONF exists from firmware 1.24, or on model major >= 4."""
    return info.firmware >= 0x0118 or info.major >= 4


LEGACY_TYPICAL = 1   # Express, as the SDK picks for firmware without GET_LIDAR_CONF


def legacy_modes(standard_us: float, express_us: float, max_m: float) -> tuple[ScanMode, ...]:
    """Mode list for firmware without GET_LIDAR_CONF: SCAN and legacy EXPRESS
    (started with working mode 0, i.e. ``A5 82 05 00 00 00 00 00 22``)."""
    return (ScanMode(0, "Standard", standard_us, max_m, STD), ScanMode(0, "Express", express_us, max_m, EXP))
