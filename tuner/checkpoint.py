"""Resumable runs: a text checkpoint from which ``tuner tune --resume RUN`` continues.

pycma's ``CMAEvolutionStrategy`` and the state of scipy's differential evolution
and Nelder--Mead (inside running scipy calls) cannot be written as text, and
pickles are not allowed. A run is instead resumed by *deterministic replay*.
``checkpoint.json``, rewritten atomically after every generation, holds what
the run started from (the spec's text, the seed, budget, optimiser and its
options, the feasibility findings) and every objective call made so far: the
number of rows asked, a digest of those rows, and the losses told back.

Resuming re-creates the optimisers from the seed and answers the recorded calls
from the checkpoint without simulating, checking that each batch asked is the
one recorded, then simulates from the first unrecorded call on. The optimisers,
their random draws included, are deterministic functions of the seed and of the
losses they are told, so the resumed run passes through exactly the states of
the interrupted one (the RNG state is recovered, not stored) and ends with the
result of an uninterrupted run. This holds for every optimiser and across
``optimiser.stages``, with no per-optimiser code.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import signal
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from tuner.errors import SpecError
from tuner.optimisers import NEEDS_PROBLEM
from tuner.problem import Problem, build
from tuner.records import plain, write_text
from tuner.spec import load_text

__all__ = ["CHECKPOINT", "RunStart", "Journal", "resume", "sigterm_as_interrupt"]

CHECKPOINT = "checkpoint.json"
_FORMAT = 1


@dataclass(frozen=True)
class RunStart:
    """What a run was started with, so that a resume continues the same run.

    Attributes
    ----------
    spec_text
        The spec file's YAML text.
    source
        Absolute path of the spec file (its folder resolves relative paths), or None.
    seed, budget, optimiser, options
        As the run used them (after the command line's overrides).
    check
        The feasibility check's findings, for the records.
    """

    spec_text: str
    source: str | None
    seed: int
    budget: int
    optimiser: str
    options: dict[str, Any]
    check: list[str]


class Journal:
    """Every objective call of a run, saved as a checkpoint and replayed on resume.

    Parameters
    ----------
    path
        The checkpoint file.
    start
        What the run was started with.
    recorded
        Calls of the interrupted run, each ``{"rows", "digest", "losses"}``, answered
        without simulating when a resumed run asks for them again.
    generations
        Generations written to ``history.jsonl`` (by the interrupted run, then as saved).
    wall_time_s
        Wall time the interrupted run had spent, s.
    """

    def __init__(self, path: Path, start: RunStart, recorded: list[dict[str, Any]] = (),
                 generations: int = 0, wall_time_s: float = 0.0) -> None:
        self.path = path
        self.start = start
        self.recorded = list(recorded)
        self.generations = generations
        self.wall_time_s = wall_time_s
        self.calls: list[dict[str, Any]] = []

    @classmethod
    def resume(cls, run_dir: Path) -> "Journal":
        """The journal of the run in ``run_dir``, ready to replay its calls.

        Raises
        ------
        SpecError
            If ``run_dir`` holds no readable checkpoint.
        """
        path = run_dir / CHECKPOINT
        try:
            data = json.loads(path.read_text())
            if data["format"] != _FORMAT:
                raise ValueError(f"format {data['format']}")
            journal = cls(path, RunStart(**data["start"]), data["calls"],
                          int(data["generations"]), float(data["wall_time_s"]))
        except OSError as exc:
            raise SpecError(str(path), f"cannot read the checkpoint: {exc.strerror}") from None
        except (ValueError, KeyError, TypeError) as exc:
            raise SpecError(str(path), f"not a tuner checkpoint ({exc})") from None
        history = run_dir / "history.jsonl"
        if history.exists():  # drop lines written after the last checkpoint
            lines = history.read_text().splitlines(keepends=True)[: journal.generations]
            write_text(history, "".join(lines))
        return journal

    def wrap(self, fun: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        """``fun`` with every call journaled; recorded calls are answered from the record.

        Raises
        ------
        SpecError
            If a replayed call asks for other rows than the recorded run did (the
            code or a package changed since), so the run cannot be continued exactly.
        """
        def journaled(Z: np.ndarray) -> np.ndarray:
            index = len(self.calls)
            digest = _digest(Z)
            if index < len(self.recorded):
                record = self.recorded[index]
                if record["digest"] != digest or record["rows"] != len(Z):
                    raise SpecError(str(self.path), f"cannot resume: objective call {index} "
                                    "asks for other candidates than the interrupted run did "
                                    "(were the code or the packages changed?)")
                losses = np.array(record["losses"], dtype=np.float64)
            else:
                losses = np.asarray(fun(Z), dtype=np.float64)
            self.calls.append({"rows": len(Z), "digest": digest, "losses": losses.tolist()})
            return losses

        return journaled

    def save(self, generations: int, wall_time_s: float) -> None:
        """Rewrite the checkpoint (atomically) with every call made so far.

        ``generations`` is the number of lines in ``history.jsonl``; ``wall_time_s``
        the run's wall time so far, s.
        """
        self.generations = generations
        data = {"format": _FORMAT, "start": asdict(self.start), "generations": generations,
                "wall_time_s": wall_time_s, "calls": self.calls}
        write_text(self.path, json.dumps(plain(data), allow_nan=False) + "\n")


def resume(run_dir: Path, args: argparse.Namespace) -> tuple[Problem, Journal]:
    """The problem and journal of ``tuner tune --resume RUN``.

    The run continues with the spec text, seed, budget and optimiser it started
    with; a command line that tries to change them is refused.
    """
    given = [flag for flag, value in (("SPEC", args.spec), ("--seed", args.seed),
                                      ("--budget", args.budget), ("--optimiser", args.optimiser),
                                      ("--out", args.out)) if value is not None]
    if given:
        raise SpecError("--resume", f"continues the run as it started: drop {', '.join(given)}")
    journal = Journal.resume(run_dir)
    if journal.start.optimiser in NEEDS_PROBLEM:
        raise SpecError("--resume", f"a {journal.start.optimiser} run cannot be resumed: IPOPT "
                                    "iterates on the CasADi loop, not through the replayable "
                                    "objective; start it again")
    source = journal.start.source
    return build(load_text(journal.start.spec_text, Path(source) if source else None)), journal


def _digest(Z: np.ndarray) -> str:
    """A short fingerprint of a batch's exact bits."""
    data = np.ascontiguousarray(Z, dtype="<f8").tobytes()
    return hashlib.sha256(data).hexdigest()[:16]


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt, as Ctrl-C (SIGINT) does.

    So a terminated run, like an interrupted one, writes its best-so-far, its
    records and a resumable checkpoint.
    """
    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
