"""Markdown read back into report blocks: how the report shows ``radiance compare``'s summary.md."""

from __future__ import annotations

import re

from radiance.report.page import Image, Para, Table

MD_IMAGE = re.compile(r"^!\[([^\]]*)\]\(([^)\s]+)\)$")


def _cells(line: str) -> tuple[str, ...]:
    """The cells of one pipe-table line, ``\\|`` unescaped."""
    return tuple(c.strip().replace("\\|", "|") for c in line.strip().strip("|").split("|"))


def markdown_blocks(text: str) -> list:
    """Para, Table and Image blocks of a Markdown text: pipe tables, lines that are just an image, other
    lines as paragraphs (headings' #s and bold **s dropped)."""
    blocks, table = [], []
    for line in text.splitlines() + [""]:
        if line.lstrip().startswith("|"):
            table.append(line)
            continue
        if table:
            rows = [_cells(r) for r in table if not set(r.replace("|", "").strip()) <= set("-: ")]
            blocks.append(Table(rows[0], tuple(rows[1:])))
            table = []
        text_line = line.strip().lstrip("#").strip().replace("**", "")
        image = MD_IMAGE.match(text_line)
        if image:
            alt, path = image.groups()
            blocks.append(Image(path, alt))
        elif text_line:
            blocks.append(Para(text_line))
    return blocks
