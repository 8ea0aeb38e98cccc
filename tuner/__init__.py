"""tuner: tune PID and fuzzy controllers by optimisation on nonlinear closed-loop simulations.

The Python API (`tuner.api`) is at the top level::

    import tuner
    spec = tuner.load_spec("configs/balancing_robot_pid.yaml")
    result = tuner.tune(spec, budget=200, seed=1)
    result.fun, result.gains, result.loops["tilt"].as_control()

It loads on first use, so importing a submodule (``tuner.plants``, ...) stays light.
"""

from __future__ import annotations

from typing import Any

from tuner.registry import TUNER_VERSION as __version__

__all__ = ["load_spec", "build_problem", "tune", "resume", "evaluate", "check", "check_plants",
           "linearise", "baseline", "robust", "pareto", "report", "export_fis", "export",
           "control_loops", "describe", "schema", "__version__"]

def __getattr__(name: str) -> Any:
    """``tuner.<function>``: the API function of that name (PEP 562)."""
    if name in __all__:
        from tuner import api

        return getattr(api, name)
    raise AttributeError(f"module 'tuner' has no attribute {name!r}")
