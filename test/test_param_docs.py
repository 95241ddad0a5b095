"""docs/parameters.md is generated from the nodes' parameter tables: it fails here when stale."""
from __future__ import annotations

import param_docs

from gait_fusion.ros import node as fusion
from leg_detector.shared.params import SHARED_PARAMETERS


def test_parameters_md_is_current() -> None:
    current = param_docs.DOC.read_text(encoding="utf-8")
    assert current == param_docs.render(), "docs/parameters.md is stale: run python tools/param_docs.py"


def test_every_parameter_has_a_row_with_its_default() -> None:
    text = param_docs.render()
    for _, _, _, specs in param_docs.executables():
        for spec in specs:
            assert f"| `{spec.name}` | {spec.type}" in text
    for spec in SHARED_PARAMETERS:
        assert f"| `{spec.name}` |" in text
    window = next(s for s in fusion.PARAMETERS if s.name == "window")
    assert f"| `window` | double | `{window.default}` | [0.5, 60.0] |" in text


def test_check_flags_a_stale_file(tmp_path, monkeypatch) -> None:
    stale = tmp_path / "parameters.md"
    stale.write_text(param_docs.render().replace("watchdog_timeout", "watchdog_timeout_s"), encoding="utf-8")
    monkeypatch.setattr(param_docs, "DOC", stale)
    assert param_docs.main(["--check"]) == 1
    stale.write_text(param_docs.render(), encoding="utf-8")
    assert param_docs.main(["--check"]) == 0
