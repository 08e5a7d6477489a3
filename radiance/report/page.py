"""The report as data (sections of paragraphs, tables and images) and its two renderings: HTML, Markdown.

Both renderings come from the same blocks, so the page and the Markdown hold the same content. The HTML
has no scripts; its styles are inline and its images are linked by relative path.
"""

from __future__ import annotations

import html
from dataclasses import dataclass


@dataclass(frozen=True)
class Image:
    """An image file of the report: path relative to the page, alt text, display width (CSS px)."""

    path: str
    alt: str
    width: int | None = None


@dataclass(frozen=True)
class Table:
    """A table; cells are text or Image."""

    header: tuple[str, ...]
    rows: tuple[tuple, ...]


@dataclass(frozen=True)
class Para:
    text: str


@dataclass(frozen=True)
class Row:
    """Blocks side by side (HTML); one after another in Markdown."""

    blocks: tuple


@dataclass(frozen=True)
class Contents:
    """Links to the sections with these titles."""

    titles: tuple[str, ...]


@dataclass(frozen=True)
class Section:
    title: str
    blocks: tuple


# ---------------------------------------------------------------- HTML and Markdown

# How each rendering begins: the mark by which a later run knows the file as its own (and may replace it).
HTML_START = ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
              '<meta name="generator" content="radiance report">')
MD_START = "<!-- written by radiance report: running it again replaces this file -->"

CSS = """body{font-family:system-ui,sans-serif;max-width:1180px;margin:1.5em auto;padding:0 1em;color:#222}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;
vertical-align:top;font-size:.92em}th{background:#f3f3f3}img{max-width:100%}td img{image-rendering:pixelated}
p.meta{color:#666;font-size:.9em}.row{display:flex;gap:2em;align-items:center;flex-wrap:wrap}
.row figure{margin:0;flex:none}.row table td{font-size:1.05em;padding:5px 12px}figcaption{color:#555;font-size:.9em}"""


def _anchor(title: str) -> str:
    return title.lower().replace(" ", "-").replace(":", "")


def _html_cell(cell) -> str:
    if isinstance(cell, Image):
        width = f' width="{cell.width}"' if cell.width else ""
        return f'<img src="{html.escape(cell.path)}" alt="{html.escape(cell.alt)}"{width}>'
    return html.escape(str(cell))


def _html_block(block) -> str:
    if isinstance(block, Row):
        return '<div class="row">' + "".join(_html_block(b) for b in block.blocks) + "</div>"
    if isinstance(block, Contents):
        links = " · ".join(f'<a href="#{_anchor(t)}">{html.escape(t)}</a>' for t in block.titles)
        return f'<p class="contents">Contents: {links}</p>'
    if isinstance(block, Para):
        return f"<p>{html.escape(block.text)}</p>"
    if isinstance(block, Image):
        return f"<figure>{_html_cell(block)}<figcaption>{html.escape(block.alt)}</figcaption></figure>"
    head = "".join(f"<th>{html.escape(h)}</th>" for h in block.header) if any(block.header) else ""
    body = "".join("<tr>" + "".join(f"<td>{_html_cell(c)}</td>" for c in row) + "</tr>" for row in block.rows)
    return f"<table>{f'<tr>{head}</tr>' if head else ''}{body}</table>"


def to_html(title: str, meta: str, sections: list[Section]) -> str:
    """One HTML page: no scripts, styles inline, images by relative path."""
    parts = [f"{HTML_START}<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             f'<p class="meta">{html.escape(meta)}</p>']
    for s in sections:
        parts.append(f'<section id="{_anchor(s.title)}"><h2>{html.escape(s.title)}</h2>')
        parts += [_html_block(b) for b in s.blocks]
        parts.append("</section>")
    return "\n".join(parts + ["</body></html>\n"])


def _md_cell(cell) -> str:
    if isinstance(cell, Image):
        return f"![{cell.alt}]({cell.path})"
    return str(cell).replace("|", "\\|")


def _md_block(block) -> str:
    if isinstance(block, Row):
        return "\n\n".join(_md_block(b) for b in block.blocks)
    if isinstance(block, Contents):
        return "Contents: " + ", ".join(f"[{t}](#{_anchor(t)})" for t in block.titles)
    if isinstance(block, Para):
        return block.text
    if isinstance(block, Image):
        return f"![{block.alt}]({block.path})\n\n*{block.alt}*"
    lines = ["| " + " | ".join(_md_cell(h) for h in block.header) + " |",
             "|" + "---|" * len(block.header)]
    return "\n".join(lines + ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows])


def to_markdown(title: str, meta: str, sections: list[Section]) -> str:
    """The same blocks as Markdown (GitHub's pipe tables), images by relative path."""
    parts = [MD_START, f"# {title}", f"*{meta}*"]
    for s in sections:
        parts.append(f"## {s.title}")
        parts += [_md_block(b) for b in s.blocks]
    return "\n\n".join(parts) + "\n"


