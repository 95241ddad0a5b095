"""rplidar_node against emulator truth, each in its own process, over a real pty and real DDS.

The emulator (``rplidar_emulator --truth-log``) logs every sample it sends:
its true acquisition time (the sample schedule: start + j*T), the clockwise
angle the SDK decodes for it, the scene's range there, and its packet's due
and write times, all in the wall clock the node stamps in.  The node runs as
``rplidar_node`` (the installed executable); this process only subscribes to
its scans and /diagnostics.  No process shares a GIL with another, so the
emulator's write schedule is as independent of the driver as a real device's.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from rclpy.node import Node
from rplidar_listener import ScanListener  # noqa: E402
from sensor_msgs.msg import LaserScan

from lidar_driver.rplidar.emulator.device import _half_step_mm
from lidar_driver.rplidar.emulator.encoder import ultra_angle_offset_deg
from lidar_driver.rplidar.emulator.harness import EmulatorProcess, NodeProcess, pty_delivery_latency
from lidar_driver.rplidar.models import PROFILES
from lidar_driver.rplidar.protocol import DeviceInfo
from lidar_driver.scan import Scan
from lidar_driver.scan_msg import scan_from_msg

pytestmark = pytest.mark.ros

# The driver's angle of a sample is at most this far from the angle the emulator logged:
# the SDK truncates to q6 (1/64 deg), floors the per-sample capsule increment in q16
# (< 1/65536 deg per sample, up to 96 samples per capsule) and the message carries q14
# (90/16384 deg).
FIT_WINDOW = 4000   # packets in the driver's lower-envelope window (rplidar_timing.SampleClock)
ANGLE_TRUNCATION_DEG = 1 / 64 + 96 / 65536 + 90 / 16384


class Listener(ScanListener):
    """The test's own node: LaserScans and /diagnostics from the node process."""

    def __init__(self, context: object, topic: str = "/front/scan") -> None:
        super().__init__(Node("rplidar_truth_listener", context=context), topic, context)

    def collect(self, n: int, timeout: float = 15.0) -> list[LaserScan]:
        return super().collect(n, timeout)

    def diagnostics(self, cond: Callable[[dict[str, str]], bool] = lambda d: True,
                    timeout: float = 5.0) -> dict[str, str]:
        """Values of the newest /diagnostics status that satisfies ``cond``."""
        found: list[dict[str, str]] = []

        def check() -> bool:
            for msg in self.diag[::-1]:
                for st in msg.status:
                    values = {kv.key: kv.value for kv in st.values}
                    values.update(level=str(int.from_bytes(st.level, "little") if isinstance(st.level, bytes)
                                            else st.level), message=st.message, hardware_id=st.hardware_id)
                    if cond(values):
                        found.append(values)
                        return True
            return False
        assert self.spin_until(check, timeout), f"no matching /diagnostics in {timeout} s: {self.diag[-1:]}"
        return found[0]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


class Live:
    def __init__(self, emu: EmulatorProcess, node: NodeProcess, listener: Listener) -> None:
        self.emu, self.node, self.listener = emu, node, listener


@pytest.fixture
def live(ros_context: object) -> Iterator[Callable[..., Live]]:
    made: list[Live] = []

    def make(model: str, scene: str = "room", **params: object) -> Live:
        emu = EmulatorProcess(model, scene)
        node = NodeProcess({"serial_port": emu.link, "frame_id": "front", "diagnostics_period": 0.3, **params},
                           {"__ns": "/front"})
        made.append(Live(emu, node, Listener(ros_context)))
        return made[-1]
    yield make
    for lv in made:
        lv.listener.close()
        code = lv.node.stop()
        lv.emu.close()
        assert code == 0, f"node exit code {code}:\n{lv.node.log[-3000:]}"


def range_tolerance(r: np.ndarray, answer_type: int) -> np.ndarray:
    """Protocol quantisation of a range (m): 0x84 varbitscale half-step (1-16 mm bands)
    + 0.5 mm rounding; the others round to 1 mm (0x82, 0x85) or 1/4 mm (0x81): 0.5 mm;
    + float32 in the message (< 1 um at 30 m)."""
    if answer_type == 0x84:
        return _half_step_mm(np.where(np.isfinite(r), r * 1000.0, 0.0)) / 1000.0 + 1e-6
    return np.full(r.shape, 0.0005 + 1e-6)


def check_against_truth(scan: Scan, truth: dict[str, np.ndarray], answer_type: int, period: float,
                        read_floor: float) -> tuple[np.ndarray, float, dict[str, float]]:
    """Every bin against the logged samples of its turn; returns the per-bin time
    errors, the time bound (``time_tolerance``) and its terms.

    Ranges: the bin holds its range interpolated at its centre between the two
    samples bracketing it (one surface), else one of the samples within half a bin
    (+ the decoders' angle truncation) of its centre angle, a valid one if there is
    one, so the published range lies within the (quantised) truth of the samples
    within one bin, and is inf only where
    all the samples certainly inside the bin (by more than the truncation) were sent
    invalid.  Times: the bin's time against the acquisition time of the sample
    nearest in angle, among the samples of its turn (acquired within half a turn of
    the bin's time less the emulator's latency floor, the shift the bound allows)."""
    n = scan.size
    a = scan.angles()
    t_bins = scan.sample_times()
    tol_t, terms = time_tolerance(truth, scan, period, answer_type, read_floor)
    sel = (truth["time"] >= scan.stamp - 0.05 - tol_t) & (truth["time"] <= scan.stamp + scan.scan_time + 0.05)
    t_tr, ang_tr, r_tr = truth["time"][sel], truth["angle_deg"][sel], truth["range_m"][sel]
    assert t_tr.size > n // 2, "the truth log does not cover this scan"
    # Candidates: the logged samples acquired within 5 % of a turn (the 0x84
    # compensation is 2 %) plus the time bound of the bin's expected time; a pick
    # beyond that fails the time check.
    w = max(8, int(0.05 * scan.scan_time / period + tol_t / period))
    t_expect = t_bins - terms["emulator_floor"]
    cand = np.clip(np.searchsorted(t_tr, t_expect)[:, None] + np.arange(-w, w + 1)[None, :], 0, t_tr.size - 1)
    theta = np.mod(-np.degrees(a), 360.0)
    d_ang = np.abs((ang_tr[cand] - theta[:, None] + 180.0) % 360.0 - 180.0)
    same_turn = np.abs(t_tr[cand] - t_expect[:, None]) <= scan.scan_time / 2
    near = same_turn & (d_ang <= 180.0 / n + ANGLE_TRUNCATION_DEG)
    covered = near.any(axis=1)
    # 0x84 only: the distance-dependent compensation moves neighbours' decoded angles
    # apart by up to its spread at a range jump, which can leave a bin with no sample
    # (the driver must publish inf there); every other format covers every bin.
    assert covered.all() or answer_type == 0x84, f"{np.sum(~covered)} bins with no sent sample near their angle"
    assert not np.isfinite(scan.ranges[~covered]).any(), "a range published in a bin no sample fell in"
    r_c = r_tr[cand]
    # a bin's range is interpolated at its centre between the two samples bracketing
    # it or is its nearest sample; the assembler takes partners up to two sample steps
    # apart (rplidar_scan_assembler._at_bin_centres), a step is at most a bin (the grid
    # is sized so), and 0x84's distance-dependent compensation can open such a gap at a
    # range jump: so it lies within the truth of the samples within two bins of the centre
    bracket = same_turn & (d_ang <= 2 * 360.0 / n + ANGLE_TRUNCATION_DEG)
    fin_c = np.where(bracket & np.isfinite(r_c), r_c, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN rows: bins whose samples were all invalid
        lo, hi = np.nanmin(fin_c, axis=1), np.nanmax(fin_c, axis=1)
    inside = same_turn & (d_ang <= 180.0 / n - ANGLE_TRUNCATION_DEG)   # in the bin whatever the truncation
    any_valid = (inside & np.isfinite(r_c)).any(axis=1)
    fin = np.isfinite(scan.ranges)
    assert not np.any(any_valid & ~fin), f"{np.sum(any_valid & ~fin)} bins inf though a sample in them had a " \
                                         f"return: {np.flatnonzero(any_valid & ~fin)[:20]} of {n}"
    tol_r = range_tolerance(scan.ranges[fin], answer_type)
    r = scan.ranges[fin]
    ok = (r >= lo[fin] - tol_r) & (r <= hi[fin] + tol_r)
    assert ok.all(), f"{np.sum(~ok)} bins off truth, max excess " \
                     f"{np.nanmax(np.maximum(lo[fin] - r, r - hi[fin])) * 1000:.2f} mm"
    nearest = cand[np.arange(n), np.argmin(np.where(same_turn, d_ang, np.inf), axis=1)]
    err = (t_bins - t_tr[nearest])[covered]
    assert np.max(np.abs(err)) <= tol_t, f"time error {np.max(np.abs(err)) * 1e6:.0f} us > {tol_t * 1e6:.0f} us " \
                                         f"({', '.join(f'{k} {v * 1e6:.0f}' for k, v in terms.items())})"
    return err, tol_t, terms


def time_tolerance(truth: dict[str, np.ndarray], scan: Scan, period: float, answer_type: int,
                   read_floor: float) -> tuple[float, dict[str, float]]:
    """Bound on |published bin time - acquisition time of its sample|, term by term:

    * T/2: the bin holds the sample nearest its angle, which the head reached up to half
      a sample step away (the grid is coarser than the samples);
    * T/2: the estimator; with zero transport latency the pipeline is within T/2 (the
      stamp's median over quantised angles, the period's lower-hull refinement);
    * the latency floor the lower-envelope fit cannot remove: it keeps the least
      latency of its window's N packets, min_p (e_p + r_p), e the emulator's write
      lateness (written - due, logged), r the read side (pty wake-up, the driver's
      read loop).  For independent e and r, some packet has both e <= e_a and
      r <= r_a with probability 1 - (1 - a^2)^N ~ 1 - exp(-N a^2); a = sqrt(9/N)
      makes the bound e_a + r_a fail with probability 1e-4.  e_a is the a-quantile
      of the logged lateness over the packets the fit had (due by the scan's end,
      within ``FIT_WINDOW`` packets; a loaded machine stalls the emulator too).  r_a
      of the driver's own read path cannot be observed from outside; a probe of the
      same path between two processes (``pty_delivery_latency``) stands for it,
      with its median rather than a low quantile since the driver's reader is
      busier than the probe's;
    * 0x84 only: the SDK's distance-dependent angle compensation moves a sample's decoded
      angle by up to its spread over the ranges sent; over omega that is time (the stamp
      centres it, the bound keeps the whole spread).
    """
    scan_time = scan.scan_time
    end = scan.stamp + scan_time
    per = {0x81: 1, 0x82: 32, 0x84: 96, 0x85: 40}[answer_type]
    fit = (truth["due"] <= end + 0.01) & (truth["due"] >= end - FIT_WINDOW * per * period)
    late = (truth["written"] - truth["due"])[fit][per - 1::per]   # one per packet
    assert late.size, "no logged packet before this scan"
    alpha = min(1.0, math.sqrt(9.0 / late.size))
    floor = float(np.quantile(late, alpha))
    spread = 0.0
    if answer_type == 0x84:
        seen = truth["range_m"][np.isfinite(truth["range_m"])]
        off = ultra_angle_offset_deg(np.round(seen * 4000.0))
        spread = float(off.max() - off.min()) * scan_time / 360.0
    terms = {"T": period, "emulator_floor": floor, "read_floor": read_floor, "compensation": spread,
             "emulator_min_late": float(np.min(late)), "emulator_median_late": float(np.median(late))}
    return period + floor + read_floor + spread, terms


def truth_covering(lv: Live, scans: list[Scan], timeout: float = 5.0) -> dict[str, np.ndarray]:
    """The emulator's truth log once it holds every sample of these scans (it is
    appended at each write, flushed every 50 ms)."""
    t_end = max(s.stamp + s.scan_time for s in scans) + 0.05
    end = time.monotonic() + timeout
    truth = lv.emu.truth()
    while (truth["time"].size == 0 or truth["time"][-1] < t_end) and time.monotonic() < end:
        time.sleep(0.05)
        truth = lv.emu.truth()
    return truth


def wait_streaming(lv: Live, mode: str) -> dict[str, str]:
    return lv.listener.diagnostics(lambda d: d.get("scan_mode") == mode and int(d.get("scans", 0)) >= 2,
                                   timeout=15.0)


@pytest.mark.parametrize("model,mode", [("A1", "Standard"), ("A1", "Express"), ("A3", "Sensitivity"),
                                        ("S2", "DenseBoost")])
def test_scans_match_emulator_truth(live: Callable[..., Live], model: str, mode: str) -> None:
    lv = live(model, scan_mode=mode)
    profile = PROFILES[model]
    pmode = profile.mode_named(mode)
    wait_streaming(lv, mode)
    scans = [scan_from_msg(m) for m in lv.listener.collect(4)]
    truth = truth_covering(lv, scans)
    period = pmode.us_per_sample * 1e-6
    assert len({s.size for s in scans}) == 1, f"N varies: {[s.size for s in scans]}"
    read_floor = pty_delivery_latency()[1]
    worst, tol_max = 0.0, 0.0
    for scan in scans:
        assert scan.frame_id == "front"
        assert scan.angle_increment == pytest.approx(-2 * math.pi / scan.size, rel=1e-6)   # float32 field
        assert scan.time_increment == pytest.approx(scan.scan_time / scan.size, rel=1e-6)
        err, tol_t, terms = check_against_truth(scan, truth, pmode.answer_type, period, read_floor)
        worst, tol_max = max(worst, float(np.max(np.abs(err)))), max(tol_max, tol_t)
    print(f"{model} {mode}: worst {worst * 1e6:.0f} us <= {tol_t * 1e6:.0f} us "
          + " ".join(f"{k} {v * 1e6:.0f}" for k, v in terms.items()))
    # Diagnostics over DDS: what the emulated device is, and a clean stream.
    d = lv.listener.diagnostics(lambda d: d.get("scan_mode") == mode)
    info = DeviceInfo(profile.model, profile.firmware, profile.hardware, bytes(range(16)))
    assert (d["model"], d["firmware"], d["hardware"], d["serial"]) == \
        (info.model_name, info.firmware_text, str(profile.hardware), info.serial_text)
    assert d["hardware_id"] == info.serial_text and d["health"] == "good" and d["level"] == "0"
    assert int(d["baudrate"]) == profile.baudrate
    assert d["checksum_failures"] == "0" and d["reconnects"] == "0"
    # The times of a whole turn pass the bound above, so the fitted period can be off by
    # at most tol_t over the samples of a turn: relative error <= tol_t / scan_time.
    assert float(d["sample_rate_hz"]) == pytest.approx(1.0 / period, rel=tol_max / scans[0].scan_time + 1e-3)


def test_rpm_change_keeps_n_and_truth(live: Callable[..., Live]) -> None:
    """Motor slows from 600 to 480 rpm mid-stream (the sample period is the device's
    crystal): every scan keeps the grid's N, scan_time follows the motor, and the
    scans after the change still match truth."""
    lv = live("A2", scan_mode="Express")
    wait_streaming(lv, "Express")
    before = lv.listener.collect(3)
    lv.emu.send("rpm 480")
    lv.listener.collect(3)             # the turn of the change and the period fit settle
    after = [scan_from_msg(m) for m in lv.listener.collect(3)]
    sizes = {len(m.ranges) for m in before} | {s.size for s in after}
    assert len(sizes) == 1, f"N varies with the motor speed: {sizes}"
    pmode = PROFILES["A2"].mode_named("Express")
    period = pmode.us_per_sample * 1e-6
    truth = truth_covering(lv, after)
    read_floor = pty_delivery_latency()[1]
    for scan in after:
        _, tol_t, _ = check_against_truth(scan, truth, pmode.answer_type, period, read_floor)
        # scan_time = 360 deg / omega, omega fitted over a turn whose times are within tol_t
        assert scan.scan_time == pytest.approx(60.0 / 480.0, rel=2 * tol_t / scan.scan_time)


def test_sim_walk_scene_ranges_equal_truth(live: Callable[..., Live]) -> None:
    """``--scene sim:line:walk:normal:0:lidar1``: the project simulator's walk (legs
    moving, each ray cast at its sample's own time) streamed as 0x85 dense capsules;
    the published ranges equal the logged scene truth within quantisation."""
    lv = live("S2", "sim:line:walk:normal:0:lidar1", scan_mode="DenseBoost")
    wait_streaming(lv, "DenseBoost")
    scans = [scan_from_msg(m) for m in lv.listener.collect(4)]
    truth = truth_covering(lv, scans)
    pmode = PROFILES["S2"].mode_named("DenseBoost")
    read_floor = pty_delivery_latency()[1]
    for scan in scans:
        check_against_truth(scan, truth, pmode.answer_type, pmode.us_per_sample * 1e-6, read_floor)
    # the scene is the walk, not a static room: the legs' ranges change between turns
    sel = np.isfinite(scans[0].ranges) & np.isfinite(scans[-1].ranges)
    assert np.max(np.abs(scans[0].ranges[sel] - scans[-1].ranges[sel])) > 0.02


def test_epoch_command_moves_the_scene_clock(live: Callable[..., Live]) -> None:
    """``epoch UNIX_S`` on stdin: scene time 0 at that wall time.  Far ahead, the
    sim walk has not begun (the walker stands at its start: two turns' ranges equal
    within quantisation); 3 s ago, it walks (they differ by more than 2 cm)."""
    lv = live("S2", "sim:line:walk:normal:0:lidar1", scan_mode="DenseBoost")
    wait_streaming(lv, "DenseBoost")

    def spread(epoch: float) -> float:
        lv.emu.send(f"epoch {epoch:.6f}")
        lv.listener.collect(2)             # the turns under way when the clock moved
        a, b = (scan_from_msg(m) for m in (lv.listener.collect(1)[0], lv.listener.collect(3)[-1]))
        sel = np.isfinite(a.ranges) & np.isfinite(b.ranges)
        return float(np.max(np.abs(a.ranges[sel] - b.ranges[sel])))

    assert spread(time.time() + 1000.0) <= 2 * range_tolerance(np.array([6.0]), 0x85)[0]
    assert spread(time.time() - 3.0) > 0.02


@pytest.mark.parametrize("model,motor_command", [("A2", "0xF0"), ("S2", "0xA8")])
def test_sigint_exits_clean_with_scan_and_motor_stopped(live: Callable[..., Live], model: str,
                                                        motor_command: str) -> None:
    """Ctrl-C on the node process: exit code 0, and the device saw STOP and motor
    off (PWM 0 on an A2's accessory board, RPM 0 on an S2) after its last scan start."""
    lv = live(model)
    lv.listener.collect(2)
    before = lv.emu.status()
    assert before["spinning"] and before["mode"] is not None
    code = lv.node.stop()
    assert code == 0, lv.node.log[-2000:]
    after = lv.emu.status()
    assert after["mode"] is None and after["rpm"] == 0 and not after["spinning"], after
    req = after["requests"]
    last_start = max(i for i, c in enumerate(req) if c in ("0x20", "0x82"))
    assert "0x25" in req[last_start:] and motor_command in req[last_start:], req[last_start:]
