"""A report as a list of blocks, written as Markdown here and as HTML by ``tuner.html``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

__all__ = ["Heading", "Paragraph", "Bullets", "Table", "Figure", "Block", "markdown"]


@dataclass(frozen=True)
class Heading:
    """A heading of ``level`` 1 (the title) to 3."""

    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    """Text with Markdown's ``**bold**`` and ```code``` marks."""

    text: str


@dataclass(frozen=True)
class Bullets:
    """A bullet list; items are text as in a Paragraph."""

    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """Column titles and rows of cells (text)."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Figure:
    """A plot: ``draw()`` returns its PNG; ``name`` is its file name without ``.png``."""

    name: str
    caption: str
    draw: Callable[[], bytes]


Block = Union[Heading, Paragraph, Bullets, Table, Figure]


def markdown(blocks: list[Block]) -> str:
    """The document as Markdown; figures link ``figures/<name>.png``, captioned below."""
    lines: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            lines.append("#" * block.level + " " + block.text)
        elif isinstance(block, Paragraph):
            lines.append(block.text)
        elif isinstance(block, Bullets):
            lines += [f"- {item}" for item in block.items]
        elif isinstance(block, Table):
            lines += ["| " + " | ".join(block.header) + " |",
                      "|" + "---|" * len(block.header)]
            lines += ["| " + " | ".join(row) + " |" for row in block.rows]
        else:
            lines += [f"![{block.name}](figures/{block.name}.png)", "", f"*{block.caption}*"]
        lines.append("")
    return "\n".join(lines)
