"""Run records on disk: one locked writer per run folder, every file written whole.

A run folder holds ``spec.yaml`` (the resolved spec), ``gains.yaml``,
``history.jsonl`` (a line per generation), ``summary.json``, ``metrics.csv``,
``traces/*.csv``, ``frequency/*.csv`` and the report (``report.md``, ``report.html``,
``figures/*.png``); `RECORDS` lists every name tuner writes there. All of it is text but
the PNGs.
Non-finite numbers (a settling time that never comes) are written as JSON ``null``.

- Every command that writes a folder opens it with `open_run`, which holds the
  folder's lock file `LOCK` (created with ``O_CREAT | O_EXCL``, holding the pid, host
  and start time) until the command ends, also on an exception or a signal. A lock
  whose process is gone is stale and taken over; a live one is refused.
- Every file is written atomically (`write_bytes`: a temporary file in the same
  folder, flushed to disk, then renamed), so a reader sees the old file or the new
  one. ``history.jsonl`` is the one append-only journal: each line is one
  ``write`` (`append_history`), and `read_history` ignores a torn last line.
- SIGINT and SIGTERM raise `Interrupted` (`interrupts`); `deferred_signals` holds
  them back while a set of records that belong together is written.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import secrets
import signal
import socket
import threading
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from types import FrameType
from typing import Any, Callable, Iterator

import numpy as np
import yaml

from tuner.errors import SpecError
from tuner.records.filenames import file_stem

__all__ = [
    "write_text", "write_bytes", "png_bytes", "write_png", "write_csv", "write_gains",
    "append_history", "read_history", "read_journal", "write_json", "write_traces", "package_versions",
    "new_run_dir", "plain", "LOCK", "RECORDS", "open_run", "run_records", "clear_records",
    "output_file", "Interrupted", "interrupts", "deferred_signals", "signal_number",
]

#: The lock file of a run folder, present while a command writes the folder.
LOCK = ".tuner.lock"

#: What tuner writes into a run folder (glob patterns relative to it): the records of
#: tune, evaluate, robust, pareto, baseline and export, and temporary files a killed
#: writer left. `clear_records` removes these and nothing else.
RECORDS = (
    "spec.yaml", "input.yaml", "gains.yaml", "best.yaml", "history.jsonl", "checkpoint.json",
    "summary.json", "metrics.csv", "noise.csv", "report.md", "report.html", "figures/*.png",
    "traces/*.csv", "frequency/*.csv", "baselines/*/baseline.json", "baselines/*/gains.yaml",
    "baseline.json", "robust.json", "robust_samples.csv", "robust.md", "robust.html",
    "pareto.csv", "pareto.png", "pareto.json", "gains/*.yaml", "export/*.fis", ".*.tmp", "*/.*.tmp",
)

#: The files whose presence makes a folder hold a run's records (`run_records`).
_RUN_MARKERS = ("summary.json", "history.jsonl", "checkpoint.json", "best.yaml",
                "robust.json", "pareto.json", "baseline.json")


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, as UTF-8."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a reader sees the old file or the new one.

    The data go to a temporary file ``.<name>.<random>.tmp`` beside ``path`` (created
    with the umask's permissions), are flushed to disk, and the file is renamed over
    ``path``; on any exception, a signal's included, the temporary file is removed.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def plain(value: Any, keep_infinite: bool = False) -> Any:
    """NumPy scalars and arrays, tuples and paths to plain Python data.

    Non-finite floats become None (JSON has no infinity) unless ``keep_infinite``
    (YAML writes ``.inf``).
    """
    if isinstance(value, dict):
        return {str(k): plain(v, keep_infinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, keep_infinite) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), keep_infinite)
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if keep_infinite or math.isfinite(value) else None
    return value


def write_json(path: Path, data: Any) -> None:
    write_text(path, json.dumps(plain(data), indent=2, allow_nan=False) + "\n")


def png_bytes(figure: Any) -> bytes:
    """A matplotlib ``Figure`` as PNG bytes (110 dpi, cropped to its contents)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    return buffer.getvalue()


def write_png(path: Path, figure: Any) -> None:
    """A matplotlib ``Figure`` as a PNG file."""
    write_bytes(path, png_bytes(figure))


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    """A CSV file; floats are written exactly (shortest round-trip form; ``inf``, ``nan``)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([repr(float(v)) if isinstance(v, float) else v for v in row]
                     for row in rows)
    write_text(path, buffer.getvalue())


def write_gains(path: Path, gains: dict[str, float], header: str,
                parallel: dict[str, dict[str, float | str]] | None = None) -> None:
    """A gains file ``gains: {loop.gain: value}`` that ``evaluate --gains`` loads.

    ``header`` becomes comment lines at the top (what produced the file, sign convention).
    ``parallel`` (``PIDLoop.equivalent`` per PID loop: the form tuned and the parallel
    gains) is written after the gains as ``parallel: {loop: {...}}``.
    """
    comments = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    document: dict[str, Any] = {"gains": {k: float(v) for k, v in gains.items()}}
    if parallel:
        document["parallel"] = parallel
    body = yaml.safe_dump(document, sort_keys=False)
    write_text(path, comments + body)


def append_history(path: Path, record: dict[str, Any]) -> None:
    """Append ``record`` as one JSON line to the journal ``path``, in one ``write`` call,
    flushed to disk: a reader finds whole lines, and at most a torn last one after a crash.
    """
    line = (json.dumps(plain(record), allow_nan=False) + "\n").encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    try:
        if os.write(fd, line) != len(line):
            raise OSError(f"{path}: a journal line was written in part (disk full?)")
        os.fsync(fd)
    finally:
        os.close(fd)


def read_history(path: Path) -> list[dict[str, Any]]:
    """The journal ``path`` (``history.jsonl``) line by line; [] if there is none.

    A last line that is torn (no newline, or not JSON: the writer died mid-line) is
    ignored (`read_journal` also says whether one was).
    """
    return read_journal(path)[0]


def read_journal(path: Path) -> tuple[list[dict[str, Any]], bool]:
    """The journal's entries, as `read_history`, and whether a torn last line was left out.

    Raises
    ------
    SpecError
        If a line before the last is not a JSON object.
    """
    if not path.is_file():
        return [], False
    try:
        lines = path.read_text(encoding="utf-8").split("\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(str(path), f"cannot read the history: {exc}") from None
    complete, torn = lines[:-1], lines[-1]   # text after the last newline is torn
    entries = []
    for number, line in enumerate(complete, start=1):
        try:
            entry = json.loads(line)
        except (ValueError, RecursionError):
            entry = None
        if not isinstance(entry, dict):
            if number == len(complete) and not torn:  # the last line, cut short
                return entries, True
            raise SpecError(str(path), f"line {number}: not a JSON object")
        entries.append(entry)
    return entries, bool(torn.strip())


def write_traces(path: Path, t: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """A CSV of time (s) and the named columns, one row per sample, every number as the
    shortest text that reads back to the same double (so a record can be replayed
    exactly: the exported C controller driven by the recorded measurements)."""
    names = ["t"] + list(columns)
    data = np.column_stack([t] + [np.asarray(c) for c in columns.values()])
    lines = [",".join(names)]
    lines += [",".join(map(repr, row.tolist())) for row in data]
    write_text(path, "\n".join(lines) + "\n")


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a result depends on."""
    out = {"python": platform.python_version()}
    for name in ("tuner", "numpy", "scipy", "casadi", "cma", "PyYAML", "control", "cvxpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def new_run_dir(root: Path, name: str) -> Path:
    """Create ``root/<name's file stem>-<UTC timestamp>`` (`tuner.records.filenames`), made
    unique with a suffix ``-1``, ``-2``, ...

    The folder is created exclusively, so two commands started in the same second
    get two folders.
    """
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    base = root / f"{file_stem(name)}-{stamp}"
    root.mkdir(parents=True, exist_ok=True)
    path, i = base, 1
    while True:
        try:
            path.mkdir()
            return path
        except FileExistsError:
            path = Path(f"{base}-{i}")
            i += 1


# --- one writer per run folder -------------------------------------------------------------

@contextlib.contextmanager
def open_run(folder: Path | None, name: str = "run", option: str = "--out",
             create: bool = True) -> Iterator[Path]:
    """Hold the run folder ``folder`` for writing while the block runs.

    Parameters
    ----------
    folder
        The folder; None creates ``results/<name>-<UTC timestamp>`` (`new_run_dir`).
    name
        The new folder's name before its timestamp.
    option
        The command-line option that named ``folder``, for error messages.
    create
        Create ``folder`` (and its parents) if it does not exist; else it must exist.

    Yields
    ------
    Path
        The folder, locked: its `LOCK` file holds this process's pid, host and start
        time, and is removed when the block ends (normally, by an exception or by a
        signal). A folder this call created and nothing was written into is removed too.

    Raises
    ------
    SpecError
        If the folder is a file, cannot be created or written, or is locked by a live
        process (one line naming the folder and the pid).
    """
    made = folder is None or not folder.exists()
    top = _outermost_missing(Path("results") if folder is None else folder)
    try:
        if folder is None:
            folder = new_run_dir(Path("results"), name)
        elif folder.exists() and not folder.is_dir():
            raise SpecError(option, f"{_shown(folder)} is a file, not a folder")
        elif not folder.exists():
            if not create:
                raise SpecError(option, f"{_shown(folder)}: no such folder")
            folder.mkdir(parents=True)
    except OSError as exc:
        raise SpecError(option, f"cannot create {_shown(folder)}: {exc.strerror}") from None
    try:
        content = _lock(folder, option)
        try:
            yield folder
        finally:
            _unlock(folder / LOCK, content)
    finally:
        if made:
            _remove_empty(folder, top)


def _outermost_missing(path: Path) -> Path | None:
    """The outermost of ``path`` and its parents that does not exist (None: it exists)."""
    missing = None
    for p in (path, *path.parents):
        if p.exists():
            break
        missing = p
    return missing


def _remove_empty(folder: Path, top: Path | None) -> None:
    """Remove ``folder`` and its parents up to ``top`` while they are empty."""
    path = folder
    while True:
        try:
            path.rmdir()
        except OSError:   # not empty: it holds records
            return
        if top is None or path == top:
            return
        path = path.parent


def _shown(path: Path | None) -> str:
    """A path for a message, cut to 80 characters."""
    text = str(path)
    return text if len(text) <= 80 else "..." + text[-77:]


def _lock(folder: Path, option: str) -> str:
    """Create ``folder``'s lock file (taking over a stale one); returns its content."""
    path = folder / LOCK
    content = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                          "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                          "token": secrets.token_hex(8)})
    for _ in range(200):   # each pass removes one stale lock, or waits for a lock being written
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            holder = _holder(path)
            if holder is not None and _alive(holder):
                raise SpecError(option, f"{_shown(folder)} is in use by process "
                                f"{holder['pid']} on {holder['host']} (since "
                                f"{holder['started']}); wait for it to end") from None
            if holder is not None or _older_than(path, 2.0):
                _take_over(path)
            else:
                time.sleep(0.02)   # its writer is between creating and writing it
            continue
        except OSError as exc:
            raise SpecError(option, f"cannot write in {_shown(folder)}: {exc.strerror}") \
                from None
        try:
            os.write(fd, content.encode())
        finally:
            os.close(fd)
        return content
    raise SpecError(option, f"cannot lock {_shown(folder)}: its lock file {LOCK} keeps "
                            "changing")


def _holder(path: Path) -> dict[str, Any] | None:
    """The lock file's pid, host and start time; None if it is empty or not a lock."""
    try:
        data = json.loads(path.read_text())
        return {"pid": int(data["pid"]), "host": str(data["host"])[:80],
                "started": str(data["started"])[:40]} if isinstance(data, dict) else None
    except FileNotFoundError:
        return {"pid": 0, "host": "", "started": ""}   # just released: a dead holder
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _alive(holder: dict[str, Any]) -> bool:
    """Whether the lock's process runs (a lock from another host counts as held)."""
    if holder["pid"] <= 0:
        return False
    if holder["host"] != socket.gethostname():
        return True
    try:
        os.kill(holder["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # another user's live process
        return True
    return True


def _older_than(path: Path, seconds: float) -> bool:
    try:
        return time.time() - path.stat().st_mtime > seconds
    except FileNotFoundError:
        return True


def _take_over(path: Path) -> None:
    """Remove the stale lock ``path``; of several takers only one removes each lock."""
    aside = path.with_name(f"{LOCK}.{os.getpid()}.{secrets.token_hex(4)}.stale")
    with contextlib.suppress(FileNotFoundError):
        os.rename(path, aside)   # atomic: a lock created meanwhile by another taker
        holder = _holder(aside)  # is moved back if it turns out to be live
        if holder is not None and _alive(holder):
            with contextlib.suppress(FileExistsError):
                os.link(aside, path)
        aside.unlink()


def _unlock(path: Path, content: str) -> None:
    """Remove the lock file if it still holds ``content`` (this holder's)."""
    with contextlib.suppress(OSError):
        if path.read_text() == content:
            path.unlink()


def run_records(folder: Path) -> list[str]:
    """The files in ``folder`` that make it hold a run's records (sorted names)."""
    return sorted(name for name in _RUN_MARKERS if (folder / name).exists())


def clear_records(folder: Path, keep: tuple[Path, ...] = ()) -> list[Path]:
    """Remove tuner's own records (`RECORDS`) from ``folder``; returns what was removed.

    Files of any other name stay, as do the files in ``keep`` (e.g. the spec being
    tuned, if it lies in the folder); a records folder (``figures/``, ...) is removed
    only once it is empty.
    """
    kept = {p.resolve() for p in keep}
    removed = []
    for pattern in RECORDS:
        for path in sorted(folder.glob(pattern)):
            if path.is_file() and not path.is_symlink() and path.resolve() not in kept:
                path.unlink()
                removed.append(path)
    folders = {p.parent for p in removed if p.parent != folder}
    for sub in sorted(folders, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):   # not empty: the user keeps files there
            sub.rmdir()
            if sub.parent != folder:
                sub.parent.rmdir()
    return removed


def output_file(path: Path, option: str) -> Path:
    """``path`` checked as a file to write (``--out FILE``): not a folder, in a folder
    that exists or can be created.

    Raises
    ------
    SpecError
        If it is a folder, or its folder cannot be created.
    """
    if path.is_dir():
        raise SpecError(option, f"{_shown(path)} is a folder; expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpecError(option, f"cannot create {_shown(path.parent)}: {exc.strerror}") \
            from None
    return path


# --- signals -------------------------------------------------------------------------------

class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C) or SIGTERM, raised where the program was.

    Parameters
    ----------
    signum
        The signal's number; the command's exit status is ``128 + signum`` (130, 143).
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def signal_number(exc: KeyboardInterrupt) -> int:
    """The signal behind ``exc``: its `Interrupted.signum`, else SIGINT."""
    return exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)


_STOPS = (signal.SIGINT, signal.SIGTERM)
#: The signals held back by the `deferred_signals` blocks now running (outermost first).
_HELD: list[list[int]] = []


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


def _hold(signum: int, frame: FrameType | None) -> None:
    _HELD[0].append(signum)


@contextlib.contextmanager
def _handling(handler: Callable[[int, FrameType | None], None]) -> Iterator[None]:
    """Within the block, ``handler`` handles SIGINT and SIGTERM; the previous handlers after."""
    previous = [signal.signal(s, handler) for s in _STOPS]
    try:
        yield
    finally:
        for s, old in zip(_STOPS, previous):
            signal.signal(s, old)


@contextlib.contextmanager
def interrupts() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise `Interrupted` (a KeyboardInterrupt).

    Outside the main thread, where Python delivers no signal, it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    with _handling(_raise):
        yield


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while the block runs, then raise `Interrupted`.

    For records that belong together (a generation's history line, best gains and
    checkpoint; the gains, metrics and summary of a run): the block is finished
    first. Nested blocks hold for the outermost one. Outside the main thread it
    does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or _HELD:
        yield
        return
    _HELD.append([])
    try:
        with _handling(_hold):
            yield
    finally:
        held = _HELD.pop()
    if held:
        raise Interrupted(held[0])


SIGN_CONVENTION = ("PID loops compute u = kp (b r - y) + ki integral(r - y) + kd d/dt (c r - y)\n"
                   "with e = r - y, b = c = 1 unless given; `parallel:` gives each PID loop\n"
                   "in this form (kp, ki, kd), whatever form it was tuned in (standard: kp, ti,\n"
                   "td, n; series). mix.<input>.<loop> is the weight of a loop's output in a\n"
                   "plant input.")
