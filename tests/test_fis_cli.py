"""`tuner export RUN --format fis`, and .fis files imported back as a controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from tuner.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER_FLC = ROOT / "configs" / "nasir2011_flc.yaml"


def _short(spec: dict) -> dict:
    for scenario in spec["scenarios"]:
        scenario["duration"] = 2
        for channel in scenario["specs"].values():
            channel.pop("settling_time", None)
    spec["baseline"]["gains"] = str(ROOT / "configs" / "gains" / "nasir2011_flc_baseline.yaml")
    return spec


def test_exported_fis_files_drive_the_same_closed_loop(tmp_path: Path) -> None:
    spec = _short(yaml.safe_load(PAPER_FLC.read_text()))
    spec["optimiser"] = {"name": "cmaes", "budget": 8, "options": {"popsize": 4}}
    source = tmp_path / "flc.yaml"
    source.write_text(yaml.safe_dump(spec, sort_keys=False))
    run = tmp_path / "run"
    assert main(["tune", str(source), "--out", str(run), "--skip-check", "--quiet"]) in (0, 1)
    assert main(["export", str(run), "--format", "fis"]) == 0
    files = sorted(p.name for p in (run / "export").iterdir())
    assert files == ["position.fis", "tilt.fis", "yaw.fis"]
    assert "[Rules]" in (run / "export" / "tilt.fis").read_text()

    imported = _short(yaml.safe_load(PAPER_FLC.read_text()))
    for loop in imported["controller"]["loops"]:
        fis = str(run / "export" / f"{loop['name']}.fis")
        for key in list(loop):
            if key not in ("name", "type", "measure", "mode"):
                del loop[key]
        loop["from_fis"] = fis
    imported.pop("baseline")
    imported_path = tmp_path / "imported.yaml"
    imported_path.write_text(yaml.safe_dump(imported, sort_keys=False))
    empty = tmp_path / "empty.yaml"
    empty.write_text("gains: {}\n")
    again = tmp_path / "again"
    main(["evaluate", str(imported_path), "--gains", str(empty), "--out", str(again)])
    for scenario in ("recover", "step"):
        original = np.loadtxt(run / "traces" / f"tuned_{scenario}.csv", delimiter=",",
                              skiprows=1)
        replayed = np.loadtxt(again / "traces" / f"empty_{scenario}.csv", delimiter=",",
                              skiprows=1)
        np.testing.assert_allclose(replayed[:, :9], original[:, :9], rtol=1e-6, atol=1e-8)
    tuned = json.loads((run / "summary.json").read_text())["controllers"][-1]
    replay = json.loads((again / "summary.json").read_text())["controllers"][0]
    assert replay["fell"] == tuned["fell"]


def test_export_of_a_folder_that_is_not_a_run_is_a_clear_error(tmp_path: Path) -> None:
    assert main(["export", str(tmp_path)]) == 2
