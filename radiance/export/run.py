"""``radiance export``: a fitted run's surface, points, Mitsuba scene and camera files, for other tools.

Every output path is checked before any work (its extension, and that export may write it:
radiance.export.outputs); the run is then opened once and the surface, when any output needs it,
extracted once (radiance.export.surface).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from radiance.errors import InputError
from radiance.export import cameras, mesh, mitsuba_scene
from radiance.export.fitted import Fitted, image_plan, load_fitted, object_box, scene_up
from radiance.export.outputs import check_file_target, check_folder_target
from radiance.export.surface import MIN_COMPONENT, Surface, extract_surface
from radiance.files import write_text


@dataclass(frozen=True)
class Targets:
    """Where to write each output (None: not asked for); see export_run."""

    mesh: Path | None = None
    points: Path | None = None
    mitsuba: Path | None = None
    transforms: Path | None = None
    colmap: Path | None = None


def checked_targets(mesh_out=None, points=None, mitsuba=None, transforms=None, colmap=None) -> Targets:
    """The outputs as Targets once each is fit to write; InputError for none at all, a bad extension, a
    path named twice or one export did not write."""
    given = {"--mesh": mesh_out, "--points": points, "--mitsuba": mitsuba, "--transforms": transforms,
             "--colmap": colmap}
    named = {flag: Path(p) for flag, p in given.items() if p is not None}
    if not named:
        raise InputError(f"nothing to export: give at least one of {', '.join(given)}")
    seen: dict[Path, str] = {}
    for flag, path in named.items():
        if path.resolve() in seen:
            raise InputError(f"{seen[path.resolve()]} and {flag} both name {path}; give each its own")
        seen[path.resolve()] = flag
    check = {"--mesh": lambda p, f: check_file_target(p, mesh.MESH_SUFFIXES, f),
             "--points": lambda p, f: check_file_target(p, mesh.POINT_SUFFIXES, f),
             "--mitsuba": lambda p, f: check_folder_target(p, mitsuba_scene.FILES, f),
             "--transforms": lambda p, f: check_file_target(p, (".json",), f),
             "--colmap": lambda p, f: check_folder_target(p, cameras.COLMAP_FILES, f)}
    for flag, path in named.items():
        check[flag](path, flag)
    return Targets(**{flag[2:]: path for flag, path in named.items()})


def export_run(run_dir, epoch: int | None = None, mesh_out=None, points=None, mitsuba=None, transforms=None,
               colmap=None, level: float | None = None, min_component: float = MIN_COMPONENT,
               mesh_res: int | None = None) -> list[str]:
    """Write the asked-for outputs of the run in ``run_dir`` at checkpoint ``epoch`` (default the newest);
    returns one line per output saying what was written.

    mesh_out: .ply / .obj / .glb isosurface; points: .ply (the dataset's sparse points, else the surface's
    vertices); mitsuba: folder for scene.xml + object.ply + sky.exr; transforms: .json; colmap: folder for
    the text model. level, min_component, mesh_res: see radiance.export.surface.extract_surface.
    """
    targets = checked_targets(mesh_out, points, mitsuba, transforms, colmap)
    fitted = load_fitted(run_dir, epoch)
    plan = image_plan(fitted) if targets.transforms or targets.colmap else None
    sparse = _sparse_points(fitted, plan) if targets.points else None
    surface = None
    if targets.mesh or targets.mitsuba or (targets.points and sparse is None):
        surface = extract_surface(fitted.field, level, min_component, mesh_res)
    lines = []
    if targets.mesh:
        mesh.write_mesh(surface, targets.mesh)
        lines.append(f"mesh written to {targets.mesh}: {_describe(surface)}")
    if targets.points:
        lines.append(_write_points(targets.points, sparse, surface))
    if targets.mitsuba:
        note = f"run {fitted.run_dir}, epoch {fitted.epoch}"
        xml = mitsuba_scene.write_mitsuba_scene(targets.mitsuba, surface, scene_up(fitted), fitted.scene.cameras[0],
                                                note)
        lines.append(f"Mitsuba scene written to {xml} (render it: mitsuba {xml})")
    if targets.transforms:
        lines.append(_write_transforms(fitted, plan, targets.transforms))
    if targets.colmap:
        _write_colmap(plan, targets.colmap)
        lines.append(f"COLMAP text model of {len(plan.cameras)} images written to {targets.colmap}")
    return lines


def _describe(surface: Surface) -> str:
    return (f"{len(surface.vertices)} vertices, {len(surface.faces)} faces, isosurface of density "
            f"{surface.level:.4g} per world unit")


def _sparse_points(fitted: Fitted, plan):
    """(P, 3) sparse world points of the run's dataset, or None when it has none (or is gone)."""
    if plan is None:
        try:
            plan = image_plan(fitted)
        except InputError:
            return None
    return plan.points if plan.points is not None and len(plan.points) else None


def _write_points(path: Path, sparse, surface: Surface | None) -> str:
    if sparse is not None:
        mesh.write_points(path, sparse)
        return f"{len(sparse)} sparse COLMAP points written to {path}"
    mesh.write_points(path, surface.vertices, surface.colors)
    return f"{len(surface.vertices)} surface points (the mesh's vertices, coloured) written to {path}"


def _write_transforms(fitted: Fitted, plan, path: Path) -> str:
    box_min, box_max = object_box(fitted)
    paths = [Path(os.path.relpath(p, path.parent.resolve())).as_posix() for p in (q.resolve() for q in plan.paths)]
    content = cameras.transforms_content(list(plan.cameras), paths, box_min, box_max, scene_up(fitted),
                                         fitted.scene.background is not None)
    write_text(path, json.dumps(content, indent=2) + "\n")
    return f"transforms.json of {len(paths)} images written to {path} (scene scaled by {content['applied_scale']:.4g})"


def _write_colmap(plan, folder: Path) -> None:
    from radiance.files import os_error

    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise os_error(exc, folder) from None
    for name, text in cameras.colmap_text(list(plan.cameras), list(plan.names), plan.points).items():
        write_text(folder / name, text)
