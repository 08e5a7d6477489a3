"""The surface of a fitted density field: an isosurface by marching cubes, small floaters dropped, each
vertex coloured by the field seen from outside.

The level. A march step of ``dt`` world units through density sigma has opacity 1 - exp(-sigma dt); the
default level is the density whose opacity over one march step (the field's final step, half a voxel) is
STEP_OPACITY = 0.05, sigma = -ln(0.95) / dt (1 / world unit): about 14 such steps make a ray half opaque.
Where the fit made a surface sharp, the density rises through every level within a voxel and the choice
hardly moves the surface. A fit that is still soft (few epochs, small images) spreads an object's density
over many steps and reaches a per-step opacity of 0.5 almost nowhere; there the level decides what the
mesh holds. The level whose mesh best outlines what the fit renders opaque (silhouettes against opacity
0.5 in its training views) came out at a per-step opacity of 0.03 to 0.065 on four small table fits,
hence 0.05. A higher level hugs the true surface more tightly on a soft fit (64-pixel, 24-view, 8-epoch
table: Chamfer distance 1.3 % of the diagonal at 0.05, 0.75 % at 0.1) but shrinks it and opens holes
(silhouette IoU against the fit's opacity there 0.96 at 0.05, 0.91 at 0.1, 0.01 at 0.5; on a 48-pixel
6-epoch fit 0.88 at 0.05 and 0.34 at 0.1). ``level`` overrides it.

The density is evaluated by calling the field (``field.sigma(points)``) on a regular lattice over its box,
never read from its raw parameters, so the surface follows the field's own parameterisation. The lattice is
padded with empty space, so a surface that touches the box closes there (vertices are then clamped to the
box). Fields in normalized device coordinates (forward-facing runs) are refused: their box reaches to
infinity, and a mesh of it would stretch the far background across the scene.

Vertex colours: the field's colour at the vertex seen along -normal (from outside, as a camera facing the
surface sees it), sRGB-encoded in [0, 1] like every colour the fields render.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from radiance.errors import InputError

STEP_OPACITY = 0.05  # see the module docstring
CHUNK = 1 << 20  # lattice points per field call
MIN_COMPONENT = 0.1  # pieces whose extent is under this fraction of the largest's are floaters (largest_components)


@dataclass(frozen=True)
class Surface:
    """A triangle mesh in world units.

    vertices: (V, 3) float64 world points; faces: (F, 3) int64 vertex indices, counter-clockwise seen from
    outside; normals: (V, 3) float64 unit outward normals; colors: (V, 3) float32 sRGB in [0, 1];
    level: the density (1 / world unit) it is the isosurface of.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    level: float


def opacity_level(step: float, opacity: float = STEP_OPACITY) -> float:
    """Density (1 / world unit) whose opacity over one march step of ``step`` world units is ``opacity``."""
    return -math.log(1.0 - opacity) / step


def lattice_axes(box_min, box_max, res: int) -> list[np.ndarray]:
    """x, y, z coordinates (world units) of a cubic lattice over the box: ``res`` points along its longest
    axis, the corners included, the same spacing along the others."""
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    spacing = float((hi - lo).max()) / (res - 1)
    counts = np.maximum(np.round((hi - lo) / spacing).astype(int) + 1, 2)
    return [lo[i] + spacing * np.arange(counts[i]) for i in range(3)]


def density_lattice(field, axes: list[np.ndarray]) -> np.ndarray:
    """(X, Y, Z) float32 density (1 / world unit) of ``field`` at the lattice points of ``axes``."""
    import drjit as dr
    import mitsuba as mi

    xs, ys, zs = np.meshgrid(*axes, indexing="ij")
    points = np.stack([xs.ravel(), ys.ravel(), zs.ravel()]).astype(np.float32)
    out = np.empty(points.shape[1], dtype=np.float32)
    with dr.suspend_grad():
        for s in range(0, points.shape[1], CHUNK):
            out[s:s + CHUNK] = np.asarray(field.sigma(mi.Point3f(*points[:, s:s + CHUNK])))
    return out.reshape(xs.shape)


def isosurface(density: np.ndarray, axes: list[np.ndarray], level: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) world, faces (F, 3) counter-clockwise seen from outside) of the ``level`` set of a
    (X, Y, Z) density lattice; InputError when nothing crosses the level."""
    import trimesh
    from skimage.measure import marching_cubes

    top = float(density.max())
    spacing = float(axes[0][1] - axes[0][0])
    if not top > level:
        raise InputError(f"no surface at level {level:.4g} (the density peaks at {top:.4g}); "
                         f"{_lower_level_hint(density, spacing, top)}")
    padded = np.pad(density, 1)  # empty space all round: surfaces that reach the box close on it
    verts, faces, _, _ = marching_cubes(padded, level, spacing=(spacing,) * 3)
    lo = np.array([a[0] for a in axes]) - spacing
    hi = np.array([a[-1] for a in axes])
    verts = np.clip(verts + lo, lo + spacing, hi)
    # scikit-image winds its triangles clockwise seen from the low-density side; clamping made some vertices
    # coincide (merged, process=True) and some triangles degenerate (dropped)
    mesh = trimesh.Trimesh(verts.astype(np.float64), faces[:, ::-1])
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def most_opaque_line(density: np.ndarray, spacing: float) -> float:
    """Opacity (in [0, 1]) of the most opaque lattice line along x, y or z through a (X, Y, Z) density
    lattice (1 / world unit) of ``spacing`` world units: 1 - exp(-the largest column sum times spacing)."""
    depth = max(float(density.sum(axis=k).max()) for k in range(3)) * spacing
    return 1.0 - math.exp(-depth)


def _lower_level_hint(density: np.ndarray, spacing: float, top: float) -> str:
    """What to do when nothing crosses the level: a lower level, unless the field holds no surface at all.

    A surface that a photo sees makes some ray through the box at least half opaque (the opacity the module
    docstring's silhouettes are taken at). When no lattice line is, lowering the level would only mesh a haze
    spread through the box (seen on a 2-epoch fit of 71 photos at 1/8 size: a haze no more than 42 % opaque
    along any line, the object nowhere in it), so the hint is then to fit longer."""
    if not top > 0:
        return "the field is empty: fit longer"
    line = most_opaque_line(density, spacing)
    if line < 0.5:
        return (f"the box holds haze, not a surface (no line through it is more than {100 * line:.0f} % opaque, "
                "an object the photos see makes one at least 50 %): fit longer")
    return f"try --level {top / 2:.4g}"


def largest_components(vertices: np.ndarray, faces: np.ndarray, min_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """(kept vertex indices (K,) int64, faces (F', 3) renumbered into them): the connected pieces (faces
    sharing an edge) whose bounding box's diagonal is at least ``min_fraction`` of the largest piece's.
    Extent, not area: floaters are a few voxels across, while a real part can be large and still hold little
    area beside the rest (thin's ball inside its cage: 4% of the area, a third of the extent)."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(faces))
    n = labels.max() + 1
    piece = np.repeat(labels, 3)  # each face corner's piece
    corners = vertices[faces.ravel()]
    lo, hi = np.full((n, 3), np.inf), np.full((n, 3), -np.inf)
    np.minimum.at(lo, piece, corners)
    np.maximum.at(hi, piece, corners)
    size = np.linalg.norm(hi - lo, axis=1)
    kept_faces = faces[size[labels] >= min_fraction * size.max()]
    used = np.unique(kept_faces)
    renumber = np.full(len(vertices), -1, dtype=np.int64)
    renumber[used] = np.arange(len(used))
    return used, renumber[kept_faces]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float64 unit outward normals: the area-weighted mean of each vertex's face normals (a lattice
    gradient would also do, but it bends where the density has a kink between lattice points)."""
    import trimesh

    return np.asarray(trimesh.Trimesh(vertices, faces, process=False).vertex_normals, dtype=np.float64)


def vertex_colors(field, vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(V, 3) float32 sRGB colours of ``field`` at world ``vertices`` seen along -``normals`` (from outside)."""
    import drjit as dr
    import mitsuba as mi

    out = np.empty((len(vertices), 3), dtype=np.float32)
    with dr.suspend_grad():
        for s in range(0, len(vertices), CHUNK):
            p = mi.Point3f(*vertices[s:s + CHUNK].T.astype(np.float32))
            d = mi.Vector3f(*(-normals[s:s + CHUNK]).T.astype(np.float32))
            out[s:s + CHUNK] = np.asarray(field.color(p, d)).T
    return np.clip(out, 0.0, 1.0)


def check_meshable(field) -> None:
    """InputError unless ``field`` is a density field over a world box (a voxel grid outside NDC)."""
    if not all(hasattr(field, name) for name in ("sigma", "color", "box_min", "box_max", "res")):
        raise InputError(f"{type(field).__name__} has no density lattice to mesh; export meshes from a voxel-grid "
                         "run (radiance fit --model grid)")
    if getattr(field, "ndc", None) is not None:
        raise InputError("this run is in normalized device coordinates (a forward-facing capture): its box "
                         "reaches to infinity and has no closed surface to mesh; refit with --ndc off")


def default_level(field) -> float:
    """The level of the module docstring: density whose opacity over the field's final march step is
    STEP_OPACITY."""
    return opacity_level(field.step * field.step_ratio)


def extract_surface(field, level: float | None = None, min_component: float = MIN_COMPONENT,
                    res: int | None = None) -> Surface:
    """The coloured isosurface of a voxel field (see the module docstring).

    level: density (1 / world unit), default ``default_level``; min_component: pieces smaller (their bounding
    box's diagonal) than this fraction of the largest are dropped (largest_components); res: lattice points
    along the box's longest axis (default twice the field's cells there, so that the trilinear field's sharp
    edges inside a cell show).
    """
    check_meshable(field)
    level = default_level(field) if level is None else float(level)
    axes = lattice_axes(field.box_min, field.box_max, res or 2 * int(field.res))
    verts, faces = isosurface(density_lattice(field, axes), axes, level)
    used, faces = largest_components(verts, faces, min_component)
    verts = verts[used]
    normals = vertex_normals(verts, faces)
    return Surface(verts, faces, normals, vertex_colors(field, verts, normals), level)
