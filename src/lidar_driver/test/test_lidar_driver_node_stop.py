"""node_stop: the first SIGINT/SIGTERM asks the spin to end, a second one
interrupts a stuck callback, none interrupts the node's destruction; the
handlers before it come back.  params_files: the file that set a parameter."""
from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from lidar_driver.node_stop import StopSignals
from lidar_driver.params_files import ParamsFileError, file_setting, load_params_file, node_name, rejection_line


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_first_signal_sets_the_event_second_interrupts(sig: signal.Signals) -> None:
    before = signal.getsignal(sig)
    with StopSignals() as stop:
        os.kill(os.getpid(), sig)
        assert stop.event.is_set() and stop.received == sig
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), sig)
        stop.cleanup()
        os.kill(os.getpid(), sig)   # while the node is destroyed: noted, nothing raised
    assert signal.getsignal(sig) == before


def test_params_files_sections_and_settings(tmp_path: Path) -> None:
    shared = tmp_path / "shared.yaml"
    shared.write_text("/**:\n  ros__parameters:\n    sensors: [a, b]\n    extrinsics:\n      b: [1.0, 2.0, 0.5]\n")
    nested = tmp_path / "nested.yaml"
    nested.write_text("/lab:\n  b_legs:\n    ros__parameters:\n      sensor: c\n")
    assert file_setting([shared, nested], "b_legs", "sensor") == (nested, "c")
    assert file_setting([shared, nested], "b_legs", "extrinsics.b") == (shared, [1.0, 2.0, 0.5])
    assert file_setting([shared, nested], "a_legs", "sensor") is None
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ParamsFileError, match=r"expected a mapping of node sections .* got list"):
        load_params_file(bad)
    section = tmp_path / "section.yaml"
    section.write_text("node:\n  ros__parameters: 5\n")
    with pytest.raises(ParamsFileError, match="node.ros__parameters must be a mapping"):
        load_params_file(section)
    argv = ["exe", "--ros-args", "--params-file", str(shared), "-r", "__node:=b_legs"]
    assert node_name(argv) == "b_legs" and node_name(argv[:4]) == ""
    assert rejection_line("exe", "b_legs", "extrinsics.b: not three numbers: extrinsics.b", [shared]) == \
        f"exe [b_legs]: parameter extrinsics.b: not three numbers (set to [1.0, 2.0, 0.5] in {shared})"
