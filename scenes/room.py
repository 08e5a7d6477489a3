"""``room``: the table scene's objects standing in a room: a textured floor and four walls, open to the sky.

The recorded scene box is the table's (the object region); floor and walls lie outside it, so rays that
leave the box see a real background, as in a photo of an object standing on a floor. Every camera rig
of ``radiance synth`` stays inside the walls. Diffuse only, lit by a white sky through the open top
(one emitter, direct lighting); dead-leaves textures on the floor and walls give SIFT corners everywhere.
"""

from __future__ import annotations

import numpy as np

from scenes import common, table

HALF_WIDTH = 4.5  # walls at x, y = +-4.5: the 3.7-unit rigs reach 3.64 from the axis, the forward rig 3.35
FLOOR_Z = -0.6  # the slab's bottom: the objects stand on the floor
WALL_TOP = 4.0  # above the highest hemisphere camera (3.7 sin 85 deg + target = 3.69)
ALBEDO = 0.7
# Radiance of the sky seen through the open top. An emitting square over the opening, not an environment
# map: light reaches the room only through the opening, and sampling the square's area sends every shadow
# ray there (a constant environment, sampled over the whole sphere, rendered 10 dB noisier at 256 spp).
SKY = 2.0
SURROUNDINGS = ("floor", "wall_0", "wall_1", "wall_2", "wall_3", "sky")


def quad(corners: np.ndarray, uv: np.ndarray):
    """(positions (4, 3), faces (2, 3), uv (4, 2)) of a planar quad; corners in counter-clockwise order seen
    from the side its normal points to."""
    return (np.asarray(corners, np.float32), np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
            np.asarray(uv, np.float32))


def surroundings() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """name -> quad of the floor (normal +z, its texture tiled 2 x 2) and the four walls (normals inwards,
    each showing another part of the wall texture so no two walls look alike)."""
    h, z0, z1 = HALF_WIDTH, FLOOR_Z, WALL_TOP
    out = {"floor": quad([[-h, -h, z0], [h, -h, z0], [h, h, z0], [-h, h, z0]],
                         [[0, 0], [2, 0], [2, 2], [0, 2]])}
    corners = np.array([[h, -h], [h, h], [-h, h], [-h, -h], [h, -h]])  # counter-clockwise seen from above
    v1 = (z1 - z0) / (2 * h)  # square texels: the texture spans one wall's width
    for k in range(4):
        (xa, ya), (xb, yb) = corners[k + 1], corners[k]  # reversed: walls face the room's inside
        u0 = 0.37 * k  # a different horizontal slice of the texture per wall
        out[f"wall_{k}"] = quad([[xa, ya, z0], [xb, yb, z0], [xb, yb, z1], [xa, ya, z1]],
                                [[u0, 0], [u0 + 1, 0], [u0 + 1, v1], [u0, v1]])
    return out


def build() -> dict:
    """Mitsuba scene dict (no sensor, no integrator) of the room scene."""
    import mitsuba as mi

    scene = table.build()
    del scene["env"]  # the sky: an emitting square over the opening, sampled by area (see SKY)
    scene["sky"] = {"type": "rectangle", "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [SKY] * 3}},
                    "to_world": mi.ScalarTransform4f().translate([0, 0, WALL_TOP]).rotate([1, 0, 0], 180)
                    .scale([HALF_WIDTH, HALF_WIDTH, 1])}
    # larger, paler discs than the objects' textures: the room reads as background, still full of corners
    floor_tex = common.dead_leaves(1024, 3000, seed=4, r_min=6.0, r_max=250.0, saturation=(0.0, 0.3),
                                   value=(0.3, 1.0))
    wall_tex = common.dead_leaves(1024, 3000, seed=5, r_min=6.0, r_max=250.0, saturation=(0.1, 0.5),
                                  value=(0.4, 1.0))
    for name, (pos, faces, uv) in surroundings().items():
        tex = floor_tex if name == "floor" else wall_tex
        bsdf = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": common.bitmap(ALBEDO * tex)}}
        scene[name] = common.mesh(name, pos, faces, uv, bsdf)
    return scene


SPEC = common.SceneSpec(
    name="room",
    description="the table scene inside a textured room (floor, four walls, open sky): background beyond the box",
    build=build,
    bbox=table.SPEC.bbox,
    background=None,
    spp=256,
    integrator={"type": "direct"},
    camera_distance=table.SPEC.camera_distance,
    fov_x_deg=table.SPEC.fov_x_deg,
    surroundings=SURROUNDINGS,
)
