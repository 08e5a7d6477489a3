"""Isosurfaces of analytic fields: the level rule, world placement, outward normals, colours seen from
outside, floaters dropped, surfaces closed at the box, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sphere_fields import SphereField

from radiance.errors import InputError
from radiance.export.surface import (STEP_OPACITY, default_level, density_lattice, extract_surface,
                                     lattice_axes, most_opaque_line, opacity_level)


def test_opacity_level_gives_that_opacity_over_one_step():
    # opacity over a step dt at density sigma is 1 - exp(-sigma dt): at the level it is the asked opacity
    step = 0.03
    assert 1 - math.exp(-opacity_level(step, 0.5) * step) == pytest.approx(0.5)
    assert opacity_level(step, 0.5) == pytest.approx(math.log(2) / step)
    field = SphereField([((0, 0, 0), 0.5)], res=40)  # step 2 / 40, step_ratio 0.5
    assert default_level(field) == pytest.approx(-math.log(1 - STEP_OPACITY) / 0.025)


def test_sphere_surface_lies_at_the_level_radius_with_outward_normals_and_outside_colours():
    field = SphereField([((0.1, -0.2, 0.05), 0.5)], res=32)
    surface = extract_surface(field, min_component=0.0)
    centre, expected = np.array([0.1, -0.2, 0.05]), field.radius_at(surface.level)
    offsets = surface.vertices - centre
    r = np.linalg.norm(offsets, axis=1)
    assert np.abs(r - expected).max() < 0.01 * expected  # lattice 64 points over 2 world units
    radial = offsets / r[:, None]
    assert (np.sum(surface.normals * radial, axis=1) > 0.98).all()  # unit normals, pointing out
    # seen along -n the analytic colour is 0.5 + 0.5 n (sRGB), clipped to [0, 1]
    np.testing.assert_allclose(surface.colors, 0.5 + 0.5 * surface.normals, atol=1e-4)
    # faces wind counter-clockwise from outside: the right-hand normal of each face points away from the centre
    a, b, c = (surface.vertices[surface.faces[:, k]] for k in range(3))
    face_normals = np.cross(b - a, c - a)
    assert (np.sum(face_normals * ((a + b + c) / 3 - centre), axis=1) > 0).all()


def test_small_floaters_are_dropped_unless_asked_to_keep_them():
    field = SphereField([((0, 0, 0), 0.5), ((0.75, 0.75, 0.75), 0.15)], res=32)
    kept = extract_surface(field, min_component=0.0)
    filtered = extract_surface(field, min_component=0.2)  # at the level radii 0.42 and 0.07: 0.16 of the extent
    far = lambda s: (np.linalg.norm(s.vertices - 0.75, axis=1) < 0.2).sum()  # noqa: E731
    assert far(kept) > 0 and far(filtered) == 0
    assert len(filtered.vertices) < len(kept.vertices)


def test_a_part_with_little_area_but_a_real_extent_is_kept_by_default():
    # at the level, radii 0.52 and 0.10: the small sphere holds 4% of the area (thin's ball inside its cage
    # held 4.3% and was dropped as a floater when pieces were judged by area) but a fifth of the extent
    field = SphereField([((-0.2, -0.2, -0.2), 0.6), ((0.7, 0.7, 0.7), 0.186)], res=32)
    level = default_level(field)
    assert (field.radius_at(level, 1) / field.radius_at(level, 0)) ** 2 < 0.05
    surface = extract_surface(field)
    assert (np.linalg.norm(surface.vertices - 0.7, axis=1) < 0.2).sum() > 0


def test_a_surface_that_reaches_the_box_closes_on_it_inside_the_box():
    field = SphereField([((0, 0, 0), 3.0)], res=16)  # fills the whole box
    surface = extract_surface(field)
    assert surface.vertices.min() >= -1.0 and surface.vertices.max() <= 1.0
    assert np.abs(surface.vertices).max(axis=1).min() == pytest.approx(1.0)  # every vertex on the box's faces
    import trimesh

    assert trimesh.Trimesh(surface.vertices, surface.faces).is_watertight


def test_no_surface_at_the_level_names_the_level_and_a_lower_one():
    field = SphereField([((0, 0, 0), 0.5)], slope=20.0)  # peaks at 10 per world unit, at the centre
    # a 65-point lattice has a point at the centre; the line through it has optical depth
    # 20 * (2 * 0.5^2 / 2) = 5, opacity 0.99: an object, which a lower level meshes
    lattice = density_lattice(field, lattice_axes(field.box_min, field.box_max, 65))
    assert most_opaque_line(lattice, 2 / 64) == pytest.approx(1 - math.exp(-5.0), abs=0.01)
    with pytest.raises(InputError, match=r"no surface at level 30 \(the density peaks at 10\); try --level 5$"):
        extract_surface(field, level=30.0, res=65)


def test_no_surface_in_a_haze_says_fit_longer_not_a_lower_level():
    # density 0.1 (3 - r) over the box [-1, 1]^3: 0.13 to 0.3 per world unit; the line through the centre has
    # the largest optical depth, 0.1 * (6 - 1) = 0.5, opacity 0.39: a haze, whose isosurface is no object
    field = SphereField([((0, 0, 0), 3.0)], slope=0.1)
    lattice = density_lattice(field, lattice_axes(field.box_min, field.box_max, 65))
    assert most_opaque_line(lattice, 2 / 64) == pytest.approx(1 - math.exp(-0.5), abs=0.01)
    with pytest.raises(InputError, match=r"peaks at 0\.3\).*haze, not a surface .*than 40 % opaque.*fit longer$") \
            as caught:
        extract_surface(field, res=65)
    assert "--level" not in str(caught.value)


def test_fields_without_a_density_lattice_or_in_ndc_are_refused():
    with pytest.raises(InputError, match="normalized device coordinates"):
        extract_surface(SphereField([((0, 0, 0), 0.5)], ndc=object()))
    with pytest.raises(InputError, match="voxel-grid run"):
        extract_surface(object())
