"""``table``: a textured vase, box and ball standing on a textured round slab under soft white light.

Diffuse only, lit by the constant white environment (which is also the background), so shading is
ambient occlusion; the dead-leaves textures give SIFT corners at every scale.
"""

from __future__ import annotations

import numpy as np

from scenes import common

ALBEDO = 0.85  # keep albedos physical (< 1) so interreflection-free shading stays plausible


def _vase():
    """(positions, faces, uv) of a closed vase: flat bottom, bulging body, narrow neck, flat top."""
    t = np.linspace(0.0, 1.0, 64)
    r = 0.17 + 0.15 * np.sin(np.pi * np.minimum(t / 0.8, 1.0)) ** 1.5 + 0.05 * np.clip((t - 0.85) / 0.15, 0, 1)
    z = -0.5 + 0.95 * t
    side = np.stack([r, z], 1)
    bottom = np.stack([np.linspace(0, r[0], 8), np.full(8, z[0])], 1)
    top = np.stack([np.linspace(r[-1], 0, 8), np.full(8, z[-1])], 1)
    return common.revolve([bottom, side, top], 128)


def build() -> dict:
    """Mitsuba scene dict (no sensor, no integrator) of the table scene."""
    import mitsuba as mi

    T = mi.ScalarTransform4f
    vase_tex = common.dead_leaves(1024, 10000, seed=1, r_min=3.0, r_max=100.0)
    base_tex = common.dead_leaves(1024, 10000, seed=2, r_min=3.0, r_max=120.0, saturation=(0.2, 0.9))
    box_tex = common.dead_leaves(512, 3000, seed=3, r_min=2.0, r_max=60.0)

    def diffuse(tex):
        return {"type": "diffuse", "reflectance": common.bitmap(ALBEDO * tex)}

    return {
        "type": "scene",
        "env": common.environment(1.0),
        "base": common.mesh("base", *common.slab(1.0, -0.6, -0.5), diffuse(base_tex)),
        "vase": common.mesh("vase", *_vase(), diffuse(vase_tex)),
        "box": {"type": "cube", "bsdf": diffuse(box_tex),
                "to_world": T().translate([0.5, 0.35, -0.3]).rotate([0, 0, 1], 30).scale(0.2)},
        "ball": {"type": "sphere", "center": [-0.5, -0.3, -0.32], "radius": 0.18, "bsdf": diffuse(box_tex)},
    }


SPEC = common.SceneSpec(
    name="table",
    description="textured vase, box and ball on a textured slab; diffuse, soft white light",
    build=build,
    bbox=((-1.0, -1.0, -0.6), (1.0, 1.0, 0.5)),
    background=(1.0, 1.0, 1.0),
    spp=256,
    integrator={"type": "direct"},
    camera_distance=3.7,
    fov_x_deg=40.0,
)
