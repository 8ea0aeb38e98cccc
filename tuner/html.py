"""A report's blocks as one self-contained HTML page: inline CSS, PNGs as base64.

The page needs no network and no other file: it opens offline as it is.
"""

from __future__ import annotations

import base64
import html
import re

from tuner.document import Block, Bullets, Figure, Heading, Paragraph, Table

__all__ = ["html_page"]

_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; color: #222; margin: 0; background: #fafafa; }
main { max-width: 1100px; margin: 0 auto; padding: 1.5em 2em 4em; background: #fff; }
h1 { font-size: 1.6em; border-bottom: 2px solid #ddd; padding-bottom: .3em; }
h2 { font-size: 1.3em; margin-top: 2em; border-bottom: 1px solid #eee; }
h3 { font-size: 1.05em; margin-bottom: .3em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: .92em; }
th, td { border: 1px solid #ddd; padding: .25em .6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f3f3f3; }
tr:nth-child(even) td { background: #fbfbfb; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .88em; color: #555; }
code { background: #f3f3f3; padding: 0 .25em; border-radius: 3px; }
.pass { color: #1a7f37; font-weight: bold; }
.fail { color: #c62828; font-weight: bold; }
nav ul { columns: 2; font-size: .92em; }
"""


def html_page(blocks: list[Block], images: dict[str, bytes]) -> str:
    """The page: a contents list of the sections, then every block.

    Parameters
    ----------
    blocks
        The report; its first block is the title heading.
    images
        PNG bytes of every figure, by the figure's name.
    """
    title = next((b.text for b in blocks if isinstance(b, Heading)), "report")
    sections = [b for b in blocks if isinstance(b, Heading) and b.level == 2]
    body = []
    for block in blocks:
        body.append(_block(block, images))
        if block is blocks[0] and sections:
            body.append("<nav><ul>" + "".join(
                f'<li><a href="#{_anchor(b.text)}">{_inline(b.text)}</a></li>'
                for b in sections) + "</ul></nav>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n"
            "<body>\n<main>\n" + "\n".join(body) + "\n</main>\n</body>\n</html>\n")


def _block(block: Block, images: dict[str, bytes]) -> str:
    if isinstance(block, Heading):
        level = block.level
        return f'<h{level} id="{_anchor(block.text)}">{_inline(block.text)}</h{level}>'
    if isinstance(block, Paragraph):
        return f"<p>{_inline(block.text)}</p>"
    if isinstance(block, Bullets):
        return "<ul>" + "".join(f"<li>{_inline(item)}</li>" for item in block.items) + "</ul>"
    if isinstance(block, Table):
        head = "".join(f"<th>{_inline(cell)}</th>" for cell in block.header)
        rows = "".join("<tr>" + "".join(f"<td>{_inline(cell)}</td>" for cell in row) + "</tr>"
                       for row in block.rows)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"
    assert isinstance(block, Figure)
    data = base64.b64encode(images[block.name]).decode("ascii")
    caption = _inline(block.caption)
    return (f'<figure id="{block.name}"><img alt="{html.escape(block.caption)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{caption}</figcaption></figure>')


def _inline(text: str) -> str:
    """Escape, then Markdown's ``**bold**`` and ```code``` and the ✓/✗ marks."""
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    out = re.sub(r"`(.+?)`", r"<code>\1</code>", out)
    return out.replace("✓", '<span class="pass">✓</span>').replace(
        "✗", '<span class="fail">✗</span>')


def _anchor(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
