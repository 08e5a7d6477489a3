"""The report's contents: which sections a run or a comparison gets, in which order, and the page's title.

The files they are read from are listed in ``radiance.report.sources``; each section is a function of
``radiance.report.sections``; ``radiance.report.write`` writes the page, its Markdown and its images.
"""

from __future__ import annotations

from pathlib import Path

from radiance.report.assets import Assets
from radiance.report.page import Section
from radiance.report.sections import (capture_section, comparison_section, poses_section, results_section,
                                      summary_section, training_section)
from radiance.report.sources import RunFiles, load_data, read_poses


def build(runs: list[RunFiles], compare: Path | None, assets: Assets) -> tuple[str, str, list[Section]]:
    """(title, source line, sections) of the report."""
    data = load_data(runs[0])
    poses = read_poses(Path(runs[0].config.get("data", ""))) if runs[0].config.get("data") else None
    sections = [capture_section(runs[0], data, poses, assets), poses_section(runs[0], data, poses),
                training_section(runs, assets)]
    for r in runs:
        sections.append(results_section(r, data, assets, "Results" if len(runs) == 1 else f"Results: {r.label}"))
    if compare is not None:
        sections.append(comparison_section(compare, assets))
    sections = [s for s in sections if s is not None]
    data_name = Path(runs[0].config.get("data", "")).name
    name = (compare or runs[0].folder).resolve().name + (f" of {data_name}" if data_name else "")
    meta = f"{'comparison' if compare else 'run'} {(compare or runs[0].folder).resolve()}; data " \
           f"{runs[0].config.get('data', 'unknown')}"
    return f"radiance report: {name}", meta, [summary_section(runs, poses, data, sections, assets)] + sections
