"""What several test modules share: paths, shortened specs, a linear test plant, objectives
and helpers that run the command line (plain values and functions; fixtures are in conftest.py)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import yaml

from tuner.maths.ops import Ops
from tuner.plants import plugins
from tuner.records.filenames import file_stems

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "balancing_robot_pid.yaml"
PAPER_GAINS = ROOT / "configs" / "gains" / "nasir2011_paper.yaml"


def margin_figures(*runs: Path) -> list[str]:
    """The Bode and Nyquist figure files a report of ``runs`` draws: two per loop that
    some controller has margins of (none where every closed loop is unstable)."""
    loops = list(dict.fromkeys(
        m["loop"] for run in runs
        for c in json.loads((run / "summary.json").read_text())["controllers"]
        for m in (c.get("frequency") or {}).get("loops", [])))
    return [f"{kind}_{stem}.png" for stem in file_stems(loops) for kind in ("bode", "nyquist")]


def small_spec(tmp_path: Path, file: str = "spec.yaml", **changes: object) -> Path:
    """The shipped main config, shortened (3 s scenarios, a small budget), written as
    ``file`` in ``tmp_path``; ``changes`` replace top-level sections."""
    spec = yaml.safe_load(CONFIG.read_text())
    for scenario in spec["scenarios"]:
        scenario["duration"] = 3
        for channel in scenario["specs"].values():
            channel.pop("settling_time", None)
    # the clamped position loop moves too slowly to show a rise time within 3 s
    spec["controller"]["loops"][0].pop("output_limits")
    spec["optimiser"] = {"name": "cmaes", "budget": 48, "options": {"popsize": 16}}
    spec["baseline"]["gains"] = str(PAPER_GAINS)
    del spec["baselines"]["report"]   # tests/test_baseline_report.py covers them
    spec.update(changes)
    path = tmp_path / file
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


@dataclass(frozen=True)
class ThirdOrder:
    """Three first-order lags in series, y = gain u / (s + 1)^3, plus a constant load.

    Parameters
    ----------
    gain : float
        Static gain, 1 per input unit.
    load : float
        Constant input the actuator must cancel (input units), so the equilibrium
        input is ``x1 + load``, not 0.
    """

    gain: float = 1.0
    load: float = 0.0

    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2", "y")
    state_units: ClassVar[tuple[str, ...]] = ("1", "1", "1")
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("1",)
    disturbance_names: ClassVar[tuple[str, ...]] = ("w",)
    disturbance_units: ClassVar[tuple[str, ...]] = ("1",)
    state_limits: ClassVar[dict[str, tuple[float, float]]] = {"y": (-1e6, 1e6)}

    def dynamics(self, x: Any, u: Any, d: Any, ops: Ops) -> Any:
        x1, x2, y = ops.unpack(x)
        (v,), (w,) = ops.unpack(u), ops.unpack(d)
        return ops.pack([-x1 + self.gain * (v + w - self.load), -x2 + x1, -y + x2])

    def failed(self, x: np.ndarray) -> np.ndarray:
        return ~np.all(np.isfinite(x), axis=-1) | (np.abs(x[..., 2]) >= 1e6)


#: Ultimate gain and period of 1/(s+1)^3: the phase is -180 deg at w = sqrt(3).
KU, TU = 8.0, 2 * math.pi / math.sqrt(3)

#: The main config's clamp on the position loop's output; without it, the config is the one
#: configs/gains/balancing_robot_pid_unclamped.yaml was tuned on.
POSITION_CLAMP = "      output_limits: [-3, 3]\n"


OPTIMUM = np.array([0.3, 0.7, 0.55, 0.2])


class Recorder:
    """Batched objective that records every batch it is given."""

    def __init__(self, loss):
        self.loss = loss
        self.batches: list[np.ndarray] = []

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        assert Z.dtype == np.float64 and Z.ndim == 2
        self.batches.append(Z.copy())
        return self.loss(Z)

    @property
    def rows(self) -> int:
        return sum(len(Z) for Z in self.batches)


def sphere(Z: np.ndarray) -> np.ndarray:
    return np.sum((Z - OPTIMUM) ** 2, axis=1)


def start_tune(spec: Path, out: Path, *flags: str, hold: str = "",
               hold_dir: Path | None = None) -> subprocess.Popen:
    """``tuner tune SPEC --out OUT --skip-check --quiet FLAGS`` in a subprocess; with
    ``hold``, it waits at those moments (the ``TUNER_TEST_HOLD`` hook of tuner.progress)."""
    env = dict(os.environ)
    if hold:
        env.update(TUNER_TEST_HOLD=hold, TUNER_TEST_HOLD_DIR=str(hold_dir))
    return subprocess.Popen([sys.executable, "-m", "tuner", "tune", str(spec), "--out",
                             str(out), "--skip-check", "--quiet", *flags], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    """Poll until ``path`` exists, while ``proc`` runs."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"ended with {proc.returncode}: {proc.communicate()}")
        assert time.monotonic() < deadline, f"no {path} after {timeout} s"
        time.sleep(0.02)


def load_error(tmp_path: Path, spec: dict) -> str:
    """The message of the SpecError that loading ``spec`` (written into ``tmp_path``) raises."""
    from tuner import spec as spec_module
    from tuner.errors import SpecError

    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(SpecError) as error:
        spec_module.load(path)
    return str(error.value)


def forget_plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    """An empty plugin registry and no ``TUNER_PLUGINS``, as in a new process."""
    monkeypatch.setattr(plugins, "_REGISTERED", {})
    monkeypatch.setattr(plugins, "_LOADED", [])
    monkeypatch.delenv(plugins.ENVIRONMENT, raising=False)
