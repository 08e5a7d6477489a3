"""``glossy``: a textured plastic ball, a gold torus and a chrome column on a textured slab.

The colour of these surfaces changes with the viewpoint: two coloured spot lights (warm and cool,
invisible to the camera) put moving highlights on the plastic, and the metals mirror the slab, each
other and the white environment. Path tracing to depth 3 so reflections show lit surfaces.
"""

from __future__ import annotations

import math

import numpy as np

from scenes import common


BALL_CENTRE, BALL_RADIUS = (-0.3, 0.3, -0.12), 0.38


def _spot(position, intensity_rgb) -> dict:
    """Spot light at ``position`` whose cone just covers the ball.

    Only the ball is lit: a point light on the metals would also light the slab through them (a caustic
    that path tracing samples badly: seed-to-seed PSNR fell from 47 to 37 dB at 256 spp).
    """
    import mitsuba as mi

    cutoff = math.degrees(math.asin((BALL_RADIUS + 0.02) / math.dist(position, BALL_CENTRE)))
    return {"type": "spot", "intensity": {"type": "rgb", "value": intensity_rgb},
            "to_world": mi.ScalarTransform4f().look_at(origin=position, target=BALL_CENTRE, up=[0, 0, 1]),
            "cutoff_angle": cutoff, "beam_width": 0.9 * cutoff}


def build() -> dict:
    """Mitsuba scene dict (no sensor, no integrator) of the glossy scene."""
    import mitsuba as mi

    T = mi.ScalarTransform4f
    ball_tex = common.dead_leaves(1024, 6000, seed=11, r_min=4.0, r_max=120.0, value=(0.2, 0.7))
    base_tex = 0.5 * (common.checker(1024, (16, 16), (0.9, 0.9, 0.85), (0.25, 0.25, 0.3))
                      + common.dead_leaves(1024, 8000, seed=12, r_min=3.0, r_max=100.0))
    column = common.revolve([np.array([[0.0, -0.5], [0.14, -0.5]]), np.array([[0.14, -0.5], [0.14, 0.45]]),
                             np.array([[0.14, 0.45], [0.0, 0.45]])], 96)
    return {
        "type": "scene",
        "env": common.environment(1.0),
        "warm": _spot([2.0, -1.5, 2.0], [27.0, 15.0, 4.0]),
        "cool": _spot([-2.0, 1.0, 1.8], [4.0, 10.0, 27.0]),
        "base": common.mesh("base", *common.slab(1.0, -0.6, -0.5),
                            {"type": "diffuse", "reflectance": common.bitmap(0.85 * base_tex)}),
        "ball": {"type": "sphere", "center": list(BALL_CENTRE), "radius": BALL_RADIUS,
                 "bsdf": {"type": "roughplastic", "distribution": "ggx", "alpha": 0.08,
                          "diffuse_reflectance": common.bitmap(0.85 * ball_tex)}},
        "torus": common.mesh("torus", *common.torus(0.3, 0.09),
                             {"type": "roughconductor", "material": "Au", "distribution": "ggx", "alpha": 0.06},
                             to_world=np.asarray(T().translate([0.45, -0.3, -0.11]).rotate([0, 0, 1], 35)
                                                 .rotate([1, 0, 0], 90).matrix, dtype=np.float64).reshape(4, 4)),
        "column": common.mesh("column", *column,
                              {"type": "roughconductor", "material": "Cr", "distribution": "ggx", "alpha": 0.05},
                              to_world=np.asarray(T().translate([0.45, 0.5, 0.0]).matrix).reshape(4, 4)),
    }


SPEC = common.SceneSpec(
    name="glossy",
    description="textured plastic ball, gold torus, chrome column: view-dependent highlights and reflections",
    build=build,
    bbox=((-1.0, -1.0, -0.6), (1.0, 1.0, 0.5)),
    background=(1.0, 1.0, 1.0),
    spp=256,
    integrator={"type": "path", "max_depth": 3},
    camera_distance=3.7,
    fov_x_deg=40.0,
)
