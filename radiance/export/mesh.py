"""Mesh and point-cloud files (trimesh): PLY, OBJ and binary glTF, each marked as export's own
(radiance.export.outputs) and written atomically.

Colours are 8-bit sRGB per vertex, as viewers expect (PLY red/green/blue/alpha, OBJ's ``v x y z r g b``
extension, glTF COLOR_0); the Mitsuba scene writes its own PLY of linear colours (mitsuba_scene).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radiance.export.outputs import MARKER
from radiance.export.surface import Surface
from radiance.files import write_bytes

MESH_SUFFIXES = (".ply", ".obj", ".glb")
POINT_SUFFIXES = (".ply",)


def rgba8(colors: np.ndarray) -> np.ndarray:
    """(N, 4) uint8 RGBA (opaque) of (N, 3) float sRGB colours in [0, 1]."""
    rgb = np.round(np.clip(colors, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)


def marked_ply(data: bytes) -> bytes:
    """A PLY file's bytes with MARKER as a comment line after its ``format`` line."""
    magic, fmt, rest = data.split(b"\n", 2)
    return b"\n".join([magic, fmt, b"comment " + MARKER.encode(), rest])


def trimesh_of(surface: Surface):
    """trimesh.Trimesh of ``surface``: vertex normals and 8-bit sRGB vertex colours."""
    import trimesh

    return trimesh.Trimesh(surface.vertices, surface.faces, vertex_normals=surface.normals,
                           vertex_colors=rgba8(surface.colors), process=False)


def mesh_bytes(surface: Surface, suffix: str) -> bytes:
    """The file content of ``surface`` as a ``suffix`` ('.ply', '.obj' or '.glb') mesh."""
    import trimesh
    from trimesh.exchange import gltf, obj, ply

    mesh = trimesh_of(surface)
    if suffix == ".ply":
        return marked_ply(ply.export_ply(mesh, vertex_normal=True))
    if suffix == ".obj":
        return obj.export_obj(mesh, include_normals=True, header=MARKER).encode()

    def mark(tree: dict) -> None:
        tree["asset"]["generator"] = MARKER

    return gltf.export_glb(trimesh.Scene(mesh), include_normals=True, tree_postprocessor=mark)


def write_mesh(surface: Surface, path: Path) -> None:
    """Write ``surface`` to ``path`` in the format of its extension (MESH_SUFFIXES), atomically."""
    write_bytes(path, mesh_bytes(surface, Path(path).suffix.lower()))


def write_points(path: Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write (P, 3) world points (and (P, 3) float sRGB colours in [0, 1], if given) as a PLY point cloud."""
    import trimesh

    cloud = trimesh.PointCloud(np.asarray(points, np.float64), colors=None if colors is None else rgba8(colors))
    write_bytes(path, marked_ply(cloud.export(file_type="ply")))
