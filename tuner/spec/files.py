"""Files a spec refers to (gains files, other specs, ``.fis`` files) and gains files.

A referenced path resolves relative to the spec's folder (absolute paths stay as
they are) and is read with the spec's own limits (``tuner.spec.safe_yaml``). No
message quotes a referenced file's content: only its path (cut as every echoed
value) and what kind of thing was wrong.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from tuner.errors import SpecError, listed, shown
from tuner.spec import schema
from tuner.spec.safe_yaml import parse, read_text, read_yaml

__all__ = ["resolve", "referenced_file", "check_gains_text", "read_gains_file",
           "read_transfer_file"]


def resolve(given: str, base_dir: Path) -> Path:
    """``given`` relative to ``base_dir`` (an absolute path as it is)."""
    path = Path(given)
    return path if path.is_absolute() else base_dir / path


def referenced_file(given: str, base_dir: Path, where: str) -> tuple[str, Path]:
    """The text and resolved path of a file the spec names at ``where``."""
    path = resolve(given, base_dir)
    return read_text(path, f"{where}: {shown(given, 60)}"), path


def check_gains_text(text: str, where: str) -> schema.GainsModel:
    """A gains file's text, validated (names are checked when the problem is built)."""
    return schema.validate(schema.GainsModel, parse(text, where), where, echo=False)


def read_gains_file(path: Path | Mapping[str, object], names: tuple[str, ...],
                    required: tuple[str, ...] = ()) -> dict[str, float]:
    """Read a gains file (``gains: {loop.gain: value}``), checking every name.

    Parameters
    ----------
    path
        The file, or the gains themselves as a mapping ``{loop.gain: value}`` (the Python
        API's), checked the same way; their errors name the path ``gains``.
    names
        Every parameter the gains may set; another name is an error naming it.
    required
        Parameters the file must set (``evaluate --gains`` and ``tune --start`` need
        every tuned one); the others take the spec's values.
    """
    if isinstance(path, Mapping):
        where, document = "", {"gains": dict(path)}
    else:
        where, document = str(path), read_yaml(Path(path), str(path))
    model = schema.validate(schema.GainsModel, document, where, echo=False)
    field = f"{where}: gains" if where else "gains"
    for key in model.gains:
        if key not in names:
            raise SpecError(field, f"unknown parameter {shown(key, 60)}; known: " + listed(names))
    missing = [name for name in required if name not in model.gains]
    if missing:
        raise SpecError(field, f"missing tuned parameter(s): {listed(missing, 120)}")
    return dict(model.gains)


def read_transfer_file(path: Path) -> dict[str, schema.DiscreteTransfer]:
    """The PID loops' transfer functions of a ``tuner export --format control`` file.

    Raises
    ------
    SpecError
        When the file is no gains file or holds no ``transfer`` section.
    """
    model = schema.validate(schema.GainsModel, read_yaml(Path(path), str(path)), str(path),
                            echo=False)
    if not model.transfer:
        raise SpecError(f"{path}: transfer", "no PID loop's transfer functions (write them "
                                             "with tuner export --format control)")
    return dict(model.transfer)
