"""Analytic stand-ins for a fitted field, with the interface radiance.export.surface reads (sigma, color,
box, res, step): spheres of known radius, so meshes can be checked against exact geometry.

A helper module, not a test module.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


class SphereField:
    """Density slope * (radius - |p - centre|), clipped at 0, of each sphere (the largest where they
    overlap) over the box [-1, 1]^3 with ``res`` cells; colour 0.5 - 0.5 d (sRGB) seen along d, so a point
    seen from outside along -n has colour 0.5 + 0.5 n."""

    def __init__(self, spheres, slope: float = 20.0, res: int = 32, ndc=None):
        self.spheres = [(np.asarray(c, float), float(r)) for c, r in spheres]
        self.slope = slope
        self.box_min, self.box_max = np.full(3, -1.0), np.full(3, 1.0)
        self.res, self.step_ratio, self.ndc = res, 0.5, ndc

    @property
    def step(self) -> float:
        return 2.0 / self.res

    def radius_at(self, level: float, index: int = 0) -> float:
        """Radius (world units) of sphere ``index``'s isosurface at density ``level``."""
        return self.spheres[index][1] - level / self.slope

    def sigma(self, p: mi.Point3f) -> mi.Float:
        out = mi.Float(0.0)
        for c, r in self.spheres:
            out = dr.maximum(out, self.slope * (r - dr.norm(p - mi.Point3f(*(float(x) for x in c)))))
        return out

    def color(self, p: mi.Point3f, d: mi.Array3f) -> mi.Array3f:
        return mi.Array3f(0.5 - 0.5 * d.x, 0.5 - 0.5 * d.y, 0.5 - 0.5 * d.z)
