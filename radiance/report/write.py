"""``radiance report RUN_OR_COMPARE [--out OUT.html]``: OUT.html, OUT.md and OUT_files/ (every image, linked
by relative path), built in a temporary folder beside them and renamed into place, the page last.

The command replaces only a report it wrote itself: OUT.html and OUT.md begin with page.HTML_START and
page.MD_START, OUT_files/ holds a manifest.json of the files written there. When any of the three exists
without its mark (a file of the user's), the command stops in one line before writing anything.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from radiance.errors import InputError
from radiance.files import check_writable, os_error
from radiance.report.assets import Assets
from radiance.report.build import build
from radiance.report.page import HTML_START, MD_START, to_html, to_markdown
from radiance.report.sources import read_sources

MANIFEST = "manifest.json"  # in OUT_files/: {"written_by": GENERATOR, "files": [names]}
GENERATOR = "radiance report"


def _outputs(out: Path) -> tuple[Path, Path, Path]:
    """(OUT_files/, OUT.md, OUT.html): the paths the report writes, in the order they are swapped in."""
    return out.with_name(f"{out.stem}_files"), out.with_suffix(".md"), out


def _written_by_report(path: Path) -> bool:
    """Whether ``path`` (one of _outputs) is what an earlier ``radiance report`` wrote: a page or Markdown
    file that begins with its mark, or a folder of nothing but the files its manifest lists."""
    if path.is_symlink():
        return False
    if path.is_dir():
        try:
            manifest = json.loads((path / MANIFEST).read_text())
            names = set(manifest["files"]) | {MANIFEST} if manifest.get("written_by") == GENERATOR else set()
            return bool(names) and all(p.name in names and p.is_file() for p in path.iterdir())
        except (OSError, ValueError, AttributeError, KeyError, TypeError):
            return False
    start = HTML_START if path.suffix.lower() in (".html", ".htm") else MD_START
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.read(len(start)) == start
    except OSError:
        return False


def check_out(out: Path) -> None:
    """InputError unless ``out`` names an .html file in a folder this process can write, and none of the
    report's outputs there is a file or folder that ``radiance report`` did not write."""
    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"--out {out} must name an .html file (the Markdown goes beside it as .md)")
    check_writable(out.parent, "--out")
    for path in _outputs(out):
        if os.path.lexists(path) and not _written_by_report(path):
            raise InputError(f"{path} exists and was not written by radiance report; move it away or choose "
                             "another --out (the report replaces only its own files)")


def write_report(src, out=None) -> tuple[Path, Path]:
    """Write the report of a run or comparison folder ``src``; returns (HTML path, Markdown path).

    out: the .html file (default SRC/report.html); OUT.md and OUT_files/ go beside it.
    InputError (one line) for bad input, a foreign file in the way, a full disk or a folder it cannot write.
    """
    src = Path(src)
    out = Path(out) if out is not None else src / "report.html"
    check_out(out)
    runs, compare = read_sources(src)  # bad input fails before anything is written
    files, md, html = _outputs(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.stem}.tmp-", dir=out.parent))
    except OSError as exc:
        raise os_error(exc, out) from None
    try:
        assets = Assets(staging / files.name, files.name, final=files)
        title, meta, sections = build(runs, compare, assets)
        manifest = {"written_by": GENERATOR, "files": list(dict.fromkeys(assets.names))}
        for target, text in ((files / MANIFEST, json.dumps(manifest, indent=1)),
                             (md, to_markdown(title, meta, sections)), (html, to_html(title, meta, sections))):
            try:
                (staging / target.relative_to(out.parent)).write_text(text, encoding="utf-8")
            except OSError as exc:
                raise os_error(exc, target) from None
        _swap_in(staging, [files, md, html])  # the page last: it links the rest
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return html, md


def _swap_in(staging: Path, targets: list[Path]) -> None:
    """Rename staging/<name> over each target, in order. A folder in the way is first renamed into staging
    (removed with it), and put back if the rename fails."""
    for target in targets:
        old = staging / f".old-{target.name}"
        try:
            if target.is_dir() and not target.is_symlink():
                target.rename(old)
            os.replace(staging / target.name, target)
        except OSError as exc:
            if old.exists() and not os.path.lexists(target):
                old.rename(target)
            raise os_error(exc, target) from None
