"""Shared pieces of the built-in scenes: the SceneSpec record, procedural textures and meshes built in code.

Every scene uses the world frame z up, world units, object centred near the origin inside about [-1, 1]^3,
and a constant environment emitter that is both the soft fill light and the background seen by rays that
miss. Textures are (H, W, 3) float32 linear RGB, generated with a fixed seed so a scene never changes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from radiance.images import srgb_to_linear


@dataclass(frozen=True)
class SceneSpec:
    """A built-in scene and how to photograph it.

    name, description: registry key and the one line ``radiance synth --list`` prints.
    build: () -> Mitsuba scene dict (shapes and emitters, no sensor or integrator); call it only after
        the Mitsuba variant is set.
    bbox: ((minx, miny, minz), (maxx, maxy, maxz)) world AABB holding all geometry but the surroundings.
    background: sRGB colour in [0, 1] of pixels whose rays miss (the environment's radiance, encoded), or
        None when surroundings (a room) fill the background: no one colour lies behind the box.
    spp, integrator: default samples per pixel and the Mitsuba integrator dict.
    camera_distance: world units from ``target`` to the orbit / hemisphere cameras.
    fov_x_deg: horizontal (= vertical, square images) field of view, degrees.
    target: (x, y, z) world point the cameras look at.
    surroundings: keys of build()'s dict that lie outside bbox on purpose (a room's floor and walls).
    """

    name: str
    description: str
    build: Callable[[], dict]
    bbox: tuple[tuple[float, float, float], tuple[float, float, float]]
    background: tuple[float, float, float] | None
    spp: int
    integrator: dict
    camera_distance: float = 4.0
    fov_x_deg: float = 40.0
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    surroundings: tuple[str, ...] = ()


# ---------------------------------------------------------------- colour and textures

def random_colours(rng: np.random.Generator, n: int, saturation=(0.5, 1.0), value=(0.35, 1.0)) -> np.ndarray:
    """(n, 3) float64 sRGB colours with uniformly random hue and the given saturation/value ranges."""
    h = rng.random(n) * 6.0
    s = rng.uniform(*saturation, n)
    v = rng.uniform(*value, n)
    k = np.stack([(5 + h) % 6, (3 + h) % 6, (1 + h) % 6], axis=1)  # standard HSV -> RGB, per channel
    return v[:, None] - v[:, None] * s[:, None] * np.clip(np.minimum(k, 4 - k), 0, 1)


@functools.lru_cache(maxsize=8)  # scene builds repeat in one process (tests, benchmarks); ~0.5 s each
def dead_leaves(size: int, n_discs: int, seed: int, r_min: float, r_max: float,
                saturation=(0.5, 1.0), value=(0.35, 1.0)) -> np.ndarray:
    """(size, size, 3) float32 linear RGB "dead leaves" texture: overlapping random discs; read-only.

    Radii (pixels) follow the scale-invariant 1/r^3 law between r_min and r_max, so the texture has
    features at every scale: corners and blobs for SIFT, and edges finer than a pixel when minified.
    The texture wraps around (discs are drawn on a torus) so it tiles without a seam.
    """
    rng = np.random.default_rng(seed)
    u = rng.random(n_discs)
    radii = 1.0 / np.sqrt(u / r_min**2 + (1 - u) / r_max**2)  # inverse CDF of p(r) ~ r^-3
    centres = rng.random((n_discs, 2)) * size
    colours = random_colours(rng, n_discs, saturation, value)
    img = np.broadcast_to(random_colours(rng, 1, saturation, value), (size, size, 3)).copy()
    for (cx, cy), r, col in zip(centres, radii, colours):
        x0, x1, y0, y1 = int(cx - r), int(cx + r) + 2, int(cy - r), int(cy + r) + 2
        ys, xs = np.arange(y0, y1), np.arange(x0, x1)
        inside = (xs[None, :] + 0.5 - cx) ** 2 + (ys[:, None] + 0.5 - cy) ** 2 <= r * r
        img[np.ix_(ys % size, xs % size)] = np.where(inside[..., None], col, img[np.ix_(ys % size, xs % size)])
    out = srgb_to_linear(img).astype(np.float32)
    out.setflags(write=False)
    return out


def checker(size: int, cells: tuple[int, int], colour_a, colour_b) -> np.ndarray:
    """(size, size, 3) float32 linear RGB checkerboard with cells = (across, down) squares; sRGB colours."""
    ys, xs = np.mgrid[0:size, 0:size]
    odd = ((xs * cells[0] // size) + (ys * cells[1] // size)) % 2 == 1
    img = np.where(odd[..., None], np.asarray(colour_a, float), np.asarray(colour_b, float))
    return srgb_to_linear(img).astype(np.float32)


def bitmap(img: np.ndarray, filter_type: str = "bilinear") -> dict:
    """Mitsuba ``bitmap`` texture dict of a (H, W, 3) float32 linear RGB image (row 0 = v = 0)."""
    import mitsuba as mi

    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(img, dtype=np.float32)),
            "filter_type": filter_type, "raw": True}


def environment(radiance: float = 1.0) -> dict:
    """Constant environment emitter of the given linear radiance: fill light and background."""
    return {"type": "constant", "radiance": {"type": "rgb", "value": [radiance] * 3}}


# ---------------------------------------------------------------- meshes built in code

def revolve(pieces: list[np.ndarray], n_around: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle mesh of profiles revolved around the world z axis.

    pieces: list of (K, 2) float arrays of (radius, z) points, each a polyline revolved on its own (so
        sharp rims between pieces keep separate normals). Walk the outline of a solid so that its inside
        lies to the left in the (r, z) plane (bottom axis -> out -> up -> top axis): faces then wind
        counter-clockwise seen from outside and normals point out.
    n_around: segments around the axis.
    Returns positions (N, 3) float32, faces (M, 3) uint32 (degenerate triangles at the axis dropped) and
    uv (N, 2) float32 with u = angle / 2 pi and v = arc length along the profile, normalised per piece.
    """
    positions, faces, uvs, base = [], [], [], 0
    phi = np.linspace(0.0, 2 * np.pi, n_around + 1)  # the seam is duplicated so u runs 0 -> 1
    for prof in pieces:
        prof = np.asarray(prof, dtype=np.float64)
        k = len(prof)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(prof, axis=0), axis=1))])
        r, z = prof[:, 0:1], prof[:, 1:2]
        p = np.stack([r * np.cos(phi), r * np.sin(phi), np.broadcast_to(z, (k, n_around + 1))], axis=-1)
        uv = np.stack(np.broadcast_arrays(phi[None, :] / (2 * np.pi), (arc / arc[-1])[:, None]), axis=-1)
        idx = base + np.arange(k * (n_around + 1)).reshape(k, n_around + 1)
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
        tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
        positions.append(p.reshape(-1, 3))
        uvs.append(uv.reshape(-1, 2))
        faces.append(tri)
        base += k * (n_around + 1)
    pos, tri = np.concatenate(positions), np.concatenate(faces)
    area = np.linalg.norm(np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]]), axis=1)
    return pos.astype(np.float32), tri[area > 1e-12].astype(np.uint32), np.concatenate(uvs).astype(np.float32)


def mesh(name: str, positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, bsdf: dict,
         to_world: np.ndarray | None = None):
    """Mitsuba mesh from (N, 3) positions, (M, 3) faces, (N, 2) uv (world units, smooth normals)."""
    import mitsuba as mi

    if to_world is not None:
        positions = (positions @ to_world[:3, :3].T + to_world[:3, 3]).astype(np.float32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    m = mi.Mesh(name, len(positions), len(faces), props, has_vertex_normals=True, has_vertex_texcoords=True)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(np.ravel(positions).astype(np.float32))
    params["faces"] = mi.UInt32(np.ravel(faces).astype(np.uint32))
    params["vertex_texcoords"] = mi.Float(np.ravel(uv).astype(np.float32))
    params.update()  # recomputes the vertex normals from the new positions
    return m


def slab(radius: float, z_bottom: float, z_top: float, n_around: int = 128, side: bool = True):
    """(positions, faces, uv) of a closed round slab (a flat cylinder with caps), planar uv over x, y.

    uv = ((x / radius + 1) / 2, (y / radius + 1) / 2), so a square texture lies flat on the top face.
    side=False leaves the side open, for a separately textured slab_side.
    """
    rim = np.linspace(0.0, radius, 24)
    pieces = [np.stack([rim, np.full_like(rim, z_bottom)], 1),
              *([np.array([[radius, z_bottom], [radius, z_top]])] if side else []),
              np.stack([rim[::-1], np.full_like(rim, z_top)], 1)]
    pos, faces, _ = revolve(pieces, n_around)
    uv = (pos[:, :2] / radius + 1.0) / 2.0
    return pos, faces, uv.astype(np.float32)


def slab_side(radius: float, z_bottom: float, z_top: float, n_around: int = 512):
    """(positions, faces, uv) of the side of a round slab: u = angle / 2 pi around, v = 0 -> 1 upwards."""
    return revolve([np.array([[radius, z_bottom], [radius, z_top]])], n_around)


def strip_texture(square: np.ndarray, pieces: int) -> np.ndarray:
    """A (H / pieces, W * pieces, 3) strip cut from a square texture, its horizontal bands laid side by
    side: a band to wrap around a slab's side without repeating (a repeat would look alike from two sides)."""
    rows = square.shape[0] // pieces
    return np.concatenate([square[k * rows:(k + 1) * rows] for k in range(pieces)], axis=1)


def torus(major: float, minor: float, n_major: int = 96, n_minor: int = 32):
    """(positions, faces, uv) of a torus around the z axis, centred at the origin (world units)."""
    theta = np.linspace(0.0, 2 * np.pi, n_minor + 1)
    return revolve([np.stack([major + minor * np.cos(theta), minor * np.sin(theta)], 1)], n_major)
