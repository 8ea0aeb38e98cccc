"""The shipped seed-000 configs tune end to end and meet their specs (slow).

Each run is the CLI's ``tune`` on the shipped config, without the feasibility
check (see README: on this 10-state plant the check's IPOPT problem is too large
for a test). The tuned controller must meet every constraint, with no scenario
falling, and the seed's structure (the baseline) must not.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tuner.cli import main

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["double_pendulum_pdpid", "double_pendulum_flc"])
def test_config_tunes_to_meet_its_spec(tmp_path: Path, name: str) -> None:
    out = tmp_path / "run"
    status = main(["tune", str(CONFIGS / f"{name}.yaml"), "--out", str(out),
                   "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    # Stable on the nominal plant, but not with the payload's CG 0.1 m lower: tune says so.
    stability = summary["stability"]
    assert stability["stable"] is False and status == 1
    assert stability["lines"][0].startswith("nominal: marginal")
    assert any(line.startswith("c = 0.1: unstable") for line in stability["lines"])
    baseline, *_, tuned = summary["controllers"]
    assert tuned["feasible"] and not tuned["fell"]
    assert all(c["pass"] for c in tuned["constraints"])
    assert not baseline["feasible"]
    report = (out / "report.md").read_text()
    assert "*proposed*" in report
    for scenario in ("tilt", "held1", "held2", "pulse1", "pulse2", "lift", "yaw"):
        assert f"## Scenario `{scenario}`" in report
