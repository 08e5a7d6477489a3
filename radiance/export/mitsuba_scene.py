"""A Mitsuba 3 scene of a fitted object, ready to relight and to render beside other objects.

DIR/scene.xml holds, in world units and the run's world frame:

- ``object``: DIR/object.ply, the isosurface with per-vertex normals and linear-RGB vertex colours (float
  red/green/blue, read by Mitsuba as the ``vertex_color`` attribute) on a diffuse BSDF whose reflectance is
  a ``mesh_attribute`` texture of them. The colours are what the photos saw, so the capture's lighting is
  baked in; a diffuse albedo is the simplest reading of them;
- ``ground``: a grey diffuse rectangle under the object, at the mesh's lowest point along the scene's up
  vector (the run's scene frame), four times the object's radius on each side;
- ``sky``: an environment map DIR/sky.exr, a soft gradient (brighter towards the zenith, darker below the
  horizon), turned so that its pole is the scene's up;
- ``camera``: a perspective sensor of the run's first camera (``$resx`` x ``$resy`` pixels, ``$spp``
  samples: ``mitsuba -D spp=256 scene.xml``) and a path tracer.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from radiance.camera import Camera, mitsuba_perspective, mitsuba_to_world
from radiance.export.cameras import basis_around
from radiance.export.mesh import marked_ply
from radiance.export.outputs import MARKER
from radiance.export.surface import Surface
from radiance.files import os_error, write_bytes, write_text

FILES = ("scene.xml", "object.ply", "sky.exr")  # scene.xml first: it carries the marker
GROUND_SCALE = 4.0  # ground half-size / object radius
GROUND_ALBEDO = 0.5
SKY_HEIGHT = 64  # rows of the lat-long sky (width twice that)
MIN_FILM_SIDE = 512  # the sensor's film is the camera's size times the smallest factor reaching this


def ground_to_world(vertices: np.ndarray, up) -> np.ndarray:
    """(4, 4) to_world of Mitsuba's ``rectangle`` ([-1, 1]^2 at z = 0, normal +z) as the ground under
    ``vertices`` (V, 3): normal along ``up``, at the lowest vertex along it, centred under the object."""
    a, b, up = basis_around(up).T
    center = 0.5 * (vertices.min(0) + vertices.max(0))
    center = center - (center @ up - (vertices @ up).min()) * up
    half = GROUND_SCALE * float(np.linalg.norm(vertices - center, axis=1).max())
    m = np.eye(4)
    m[:3, :3] = np.stack([half * a, half * b, up], axis=1)
    m[:3, 3] = center
    return m


def sky_to_world(up) -> np.ndarray:
    """(4, 4) to_world of an ``envmap`` (its pole, the image's top row, is local +y) with the pole on ``up``."""
    a, b, up = basis_around(up).T
    m = np.eye(4)
    m[:3, :3] = np.stack([b, up, a], axis=1)  # right-handed: b x up = a
    return m


def sky_image(height: int = SKY_HEIGHT) -> np.ndarray:
    """(height, 2 height, 3) float32 linear RGB lat-long sky: row 0 is the zenith. Radiance 0.5 at the
    horizon rising to 1.2 (slightly blue) at the zenith, falling to 0.3 straight down."""
    elevation_sine = np.cos((np.arange(height) + 0.5) / height * math.pi)
    tint = np.array([0.92, 0.96, 1.0])
    above = (0.5 + 0.7 * elevation_sine)[:, None] * tint
    below = (0.5 + 0.2 * elevation_sine)[:, None] * np.ones(3)
    rows = np.where(elevation_sine[:, None] >= 0, above, below)
    return np.repeat(rows[:, None, :], 2 * height, axis=1).astype(np.float32)


def mitsuba_ply(surface: Surface) -> bytes:
    """PLY bytes of ``surface`` with vertex normals and float linear-RGB vertex colours."""
    import trimesh

    from radiance.images import srgb_to_linear

    mesh = trimesh.Trimesh(surface.vertices, surface.faces, vertex_normals=surface.normals, process=False)
    linear = srgb_to_linear(surface.colors).astype(np.float32)
    for i, name in enumerate(("red", "green", "blue")):
        mesh.vertex_attributes[name] = linear[:, i]
    return marked_ply(trimesh.exchange.ply.export_ply(mesh, vertex_normal=True))


def _matrix(m: np.ndarray) -> str:
    return '<transform name="to_world"><matrix value="' + " ".join(f"{x:.9g}" for x in np.ravel(m)) + '"/></transform>'


def sensor_xml(cam: Camera) -> str:
    """The ``camera`` sensor element of ``cam`` (film scaled up to MIN_FILM_SIDE, same field of view)."""
    p = mitsuba_perspective(cam)
    return f"""    <sensor type="perspective" id="camera">
        <float name="fov" value="{p['fov_x_deg']:.9g}"/>
        <string name="fov_axis" value="x"/>
        <float name="principal_point_offset_x" value="{p['principal_point_offset_x']:.9g}"/>
        <float name="principal_point_offset_y" value="{p['principal_point_offset_y']:.9g}"/>
        {_matrix(mitsuba_to_world(cam))}
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>"""


def scene_xml(surface: Surface, up, cam: Camera, note: str) -> str:
    """The text of scene.xml (see the module docstring); ``note`` says where the object came from."""
    scale = math.ceil(MIN_FILM_SIDE / max(cam.width, cam.height))
    return f"""<?xml version="1.0" encoding="utf-8"?>
<!-- {MARKER}: {note} -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="resx" value="{cam.width * scale}"/>
    <default name="resy" value="{cam.height * scale}"/>
    <integrator type="path"><integer name="max_depth" value="8"/></integrator>
{sensor_xml(cam)}
    <shape type="ply" id="object">
        <string name="filename" value="object.ply"/>
        <bsdf type="diffuse">
            <texture type="mesh_attribute" name="reflectance"><string name="name" value="vertex_color"/></texture>
        </bsdf>
    </shape>
    <shape type="rectangle" id="ground">
        {_matrix(ground_to_world(surface.vertices, up))}
        <bsdf type="diffuse"><rgb name="reflectance" value="{GROUND_ALBEDO}"/></bsdf>
    </shape>
    <emitter type="envmap" id="sky">
        <string name="filename" value="sky.exr"/>
        {_matrix(sky_to_world(up))}
    </emitter>
</scene>
"""


def write_mitsuba_scene(folder: Path, surface: Surface, up, cam: Camera, note: str) -> Path:
    """Write FILES into ``folder`` (created), each atomically; returns the path of scene.xml."""
    from radiance.images import write_exr

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise os_error(exc, folder) from None
    write_bytes(folder / "object.ply", mitsuba_ply(surface))
    write_exr(folder / "sky.exr", sky_image())
    write_text(folder / "scene.xml", scene_xml(surface, up, cam, note))
    return folder / "scene.xml"
