"""The summary ``radiance poses`` prints when it is done: counts, bounds, what was left out and why, and
warnings (a probable fold, too few photos)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from radiance.poses.sfm import PosesResult

FEW_PHOTOS_WARNING = 20  # fewer registered than this: a warning, NeRF-style fits need more views


def format_summary(r: PosesResult) -> str:
    """The multi-line summary ``radiance poses`` prints."""
    lines = [f"video:          {r.video.line()}"] if r.video else []
    lines += [f"photos found:   {r.found}" + (f" (+{len(r.ignored)} non-image files ignored)" if r.ignored else ""),
             f"registered:     {len(r.names)} of {r.found - len(r.skipped)} readable ({r.matcher} matching)",
             f"3D points:      {r.n_points}, mean reprojection error {r.reproj_px:.2f} px",
             f"bounds:         near {r.bounds[:, 0].min():.3g} .. far {r.bounds[:, 1].max():.3g} (world units)",
             f"largest turn between consecutive photos: {r.jumps_deg.max() if len(r.jumps_deg) else 0:.1f} deg"]
    if r.skipped:
        lines.append("unreadable, skipped: " + ", ".join(n for n, _ in r.skipped))
    in_others = {n for names in r.other_models for n in names} | set(r.dropped)
    if r.dropped:
        lines.append("placed unreliably (few, badly fitting points), left out: " + ", ".join(r.dropped))
    lost = [n for n in r.unregistered if n not in in_others]
    if lost:
        lines.append("not placed (left out of images/ and poses): " + ", ".join(lost))
    if r.unregistered and r.in_place:
        lines.append("note: images/ is the input folder and keeps the photos not placed; images_2/4/8, "
                     "poses_bounds.npy and transforms.json leave them out")
    for k, others in enumerate(r.other_models):
        lines.append(f"separate model {k + 1} (left out: only the largest model is kept): " + ", ".join(others))
    for a, b, turn, k in r.gaps:
        lines.append(f"gap:            {a} -> {b} " + (f"bridged: {k} pairs matched across it agree on a "
                                                         f"{turn:.0f} deg turn" if turn is not None else
                                                         "not bridged: no matches across it agree"))
    if r.loops is not None:
        c = r.loops
        found = ([f"{c.kept} of {c.matched} pairs between the walk's passes"] if c.matched else []) + (
            [f"{c.seam_kept} of {c.seam_matched} pairs across its gaps (matched under their poses)"]
            if c.seam_matched else [])
        outcome = (": mapped again with them" if c.closed else
                   ": mapped with them it placed fewer photos, so the walk's first mapping is kept"
                   if c.kept or c.seam_kept else "")
        lines.append(f"loops:          {' and '.join(found)} agree with its poses{outcome}")
    gaps = {(a, b): turn for a, b, turn, _ in r.gaps}
    for a, b, d in (r.folds() if r.is_sequence else []):  # unordered sets may turn anywhere
        why = (f"across a gap the matches put at {gaps[(a, b)]:.0f} deg" if gaps.get((a, b)) is not None
               else "but consecutive frames overlap")
        lines.append(f"warning: {a} -> {b} turns {d:.0f} deg, {why}: the model is probably folded (a symmetric "
                     f"scene)" + ("" if r.matcher == "sequential" else "; try --matcher sequential"))
    if len(r.names) < FEW_PHOTOS_WARNING:
        lines.append(f"warning: only {len(r.names)} photos placed; radiance fields usually need 20 or more")
    lines.append("stage times:    " + ", ".join(f"{s} {t:.1f} s" for s, t in r.stage_seconds))
    lines.append(f"dataset written to {r.scene}")
    return "\n".join(lines)
