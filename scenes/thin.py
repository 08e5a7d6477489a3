"""``thin``: a bird-cage of thin rods and wires around a finely textured ball, on a fine checkered slab.

Fine detail for grid resolution tests: rods 2 pixels wide and wires under a pixel wide at 200 px, a
checker whose cells are about 3 pixels, and a ball with a dense small-scale dead-leaves texture.
The checker is tinted by large dead-leaves patches: a plain checker around a 12-fold symmetric cage
looks the same from many sides, and structure-from-motion folded the rig onto itself
(benchmarks/poses_accuracy.py). The base is a drum whose side carries a coarse dead-leaves band: on a
thin slab the lowest views (10-15 degrees up) saw too little texture for SIFT to place them. Each rod
has its own colour: twelve identical rods gave the lowest views matches to the wrong rods, which placed
them 2-5 degrees off.
"""

from __future__ import annotations

import math

import numpy as np

from scenes import common

N_RODS = 12
ROD_RADIUS = 0.015  # about 2 px wide at 200 px and 4 world units away (pixel footprint 0.015)
WIRE_RADIUS = 0.004  # under a pixel: coverage, not shape, is what the renders show
CAGE_RADIUS, CAGE_BOTTOM, CAGE_TOP = 0.55, -0.5, 0.45
BASE_BOTTOM = -0.8  # a drum 0.3 deep: its textured side is what the lowest views see (poses_accuracy.py)
ROD_COLOURS = common.random_colours(np.random.default_rng(24), N_RODS)  # (N_RODS, 3) sRGB: see the docstring


def _rods() -> dict:
    """Vertical rods (each its own colour), diagonal wires and a thin antenna, as Mitsuba cylinder dicts."""
    shapes, mat = {}, {"type": "ref", "id": "rod_mat"}
    for k in range(N_RODS):
        a = 2 * math.pi * k / N_RODS
        x, y = CAGE_RADIUS * math.cos(a), CAGE_RADIUS * math.sin(a)
        colour = {"type": "diffuse", "reflectance": {"type": "rgb", "value": ROD_COLOURS[k].tolist()}}
        shapes[f"rod{k}"] = {"type": "cylinder", "p0": [x, y, CAGE_BOTTOM], "p1": [x, y, CAGE_TOP],
                             "radius": ROD_RADIUS, "bsdf": {"type": "twosided", "bsdf": colour}}
        b = a + 2 * math.pi / N_RODS  # a wire from this rod's foot to the next rod's top
        shapes[f"wire{k}"] = {"type": "cylinder", "p0": [x, y, CAGE_BOTTOM],
                              "p1": [CAGE_RADIUS * math.cos(b), CAGE_RADIUS * math.sin(b), CAGE_TOP],
                              "radius": WIRE_RADIUS, "bsdf": {"type": "ref", "id": "wire_mat"}}
    shapes["antenna"] = {"type": "cylinder", "p0": [0, 0, CAGE_TOP], "p1": [0, 0, 0.95], "radius": 0.008,
                         "bsdf": mat}
    shapes["antenna_tip"] = {"type": "sphere", "center": [0, 0, 0.95], "radius": 0.03, "bsdf": mat}
    return shapes


def build() -> dict:
    """Mitsuba scene dict (no sensor, no integrator) of the thin scene."""
    import mitsuba as mi

    T = mi.ScalarTransform4f
    ball_tex = common.dead_leaves(1024, 30000, seed=21, r_min=1.5, r_max=25.0)
    tint = common.dead_leaves(256, 1500, seed=22, r_min=3.0, r_max=40.0, saturation=(0.3, 1.0), value=(0.3, 1.0))
    base_tex = common.checker(1024, (64, 64), (0.95, 0.85, 0.3), (0.1, 0.2, 0.45)) * np.kron(tint, np.ones((4, 4, 1)))
    side_tex = common.strip_texture(common.dead_leaves(1024, 6000, seed=23, r_min=8.0, r_max=160.0), 5)
    ring = common.torus(CAGE_RADIUS, ROD_RADIUS, 128, 8)
    ring_mat = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.75, 0.1, 0.08]}}
    return {
        "type": "scene",
        "env": common.environment(1.0),
        "rod_mat": {"type": "twosided", "id": "rod_mat",
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.1, 0.35, 0.8]}}},
        "wire_mat": {"type": "twosided", "id": "wire_mat",
                     "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.05, 0.05, 0.05]}}},
        "base": common.mesh("base", *common.slab(1.0, BASE_BOTTOM, -0.5, side=False),
                            {"type": "diffuse", "reflectance": common.bitmap(0.85 * base_tex)}),
        "base_side": common.mesh("base_side", *common.slab_side(1.0, BASE_BOTTOM, -0.5),
                                 {"type": "diffuse", "reflectance": common.bitmap(0.85 * side_tex)}),
        "ball": {"type": "sphere", "center": [0, 0, -0.1], "radius": 0.3,
                 "bsdf": {"type": "diffuse", "reflectance": common.bitmap(0.85 * ball_tex)}},
        "ring_top": common.mesh("ring_top", *ring, ring_mat, to_world=_translate_z(CAGE_TOP)),
        "ring_mid": common.mesh("ring_mid", *ring, ring_mat, to_world=_translate_z(0.5 * (CAGE_BOTTOM + CAGE_TOP))),
        **_rods(),
    }


def _translate_z(z: float) -> np.ndarray:
    """(4, 4) float64 translation by z along the world z axis."""
    m = np.eye(4)
    m[2, 3] = z
    return m


SPEC = common.SceneSpec(
    name="thin",
    description="bird-cage of thin rods and sub-pixel wires around a finely textured ball; fine checker",
    build=build,
    bbox=((-1.0, -1.0, BASE_BOTTOM), (1.0, 1.0, 1.0)),
    background=(1.0, 1.0, 1.0),
    spp=256,
    integrator={"type": "direct"},
    camera_distance=3.9,
    target=(0.0, 0.0, 0.2),
    fov_x_deg=40.0,
)
