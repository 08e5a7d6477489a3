"""Mesh, point and Mitsuba files of an analytic sphere: they load back (trimesh, Mitsuba) with their
geometry and colours, carry export's mark, and a user's file is never overwritten."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
import trimesh
from sphere_fields import SphereField

from radiance.camera import Camera, look_at
from radiance.errors import InputError
from radiance.export.mesh import write_mesh, write_points
from radiance.export.mitsuba_scene import FILES, write_mitsuba_scene
from radiance.export.outputs import check_file_target, check_folder_target, written_by_export
from radiance.export.surface import extract_surface
from radiance.images import srgb_to_linear

CENTRE = np.array([0.1, -0.2, 0.3])


@pytest.fixture(scope="module")
def sphere():
    return extract_surface(SphereField([(CENTRE, 0.5)], res=24))


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".glb"])
def test_mesh_files_load_back_with_their_vertices_and_colours(sphere, tmp_path, suffix):
    path = tmp_path / f"mesh{suffix}"
    write_mesh(sphere, path)
    assert written_by_export(path)
    back = trimesh.load(path, force="mesh", process=False)
    assert len(back.faces) == len(sphere.faces)
    radius = np.linalg.norm(np.asarray(back.vertices) - CENTRE, axis=1)
    np.testing.assert_allclose(radius, np.linalg.norm(sphere.vertices - CENTRE, axis=1).mean(), rtol=0.02)
    # colours: 0.5 + 0.5 n in 8-bit sRGB: the +x side is redder than the -x side
    rgb = np.asarray(back.visual.vertex_colors)[:, :3].astype(float) / 255
    side = (np.asarray(back.vertices) - CENTRE)[:, 0]
    assert rgb[side > 0.4, 0].min() > 0.8 and rgb[side < -0.4, 0].max() < 0.2
    assert back.is_watertight or suffix == ".obj"  # OBJ keeps per-vertex normals, so trimesh may split seams


def test_point_cloud_keeps_points_and_colours(sphere, tmp_path):
    write_points(tmp_path / "points.ply", sphere.vertices, sphere.colors)
    back = trimesh.load(tmp_path / "points.ply", process=False)
    np.testing.assert_allclose(np.asarray(back.vertices), sphere.vertices, atol=1e-6)
    np.testing.assert_allclose(np.asarray(back.colors)[:, :3] / 255, sphere.colors, atol=0.5 / 255 + 1e-6)


def test_mitsuba_scene_has_the_object_on_the_ground_under_a_sky(sphere, tmp_path):
    up = np.array([0.0, 0.0, 1.0])
    cam = Camera(look_at(CENTRE + [0.0, -3.0, 1.0], CENTRE), 40.0, 40.0, 16.0, 16.0, 32, 32)
    xml = write_mitsuba_scene(tmp_path / "mi", sphere, up, cam, "a test sphere")
    assert sorted(p.name for p in xml.parent.iterdir()) == sorted(FILES) and written_by_export(xml)
    scene = mi.load_file(str(xml), resx=32, resy=32, spp=4)
    shapes = {s.id(): s for s in scene.shapes()}
    lowest = sphere.vertices[:, 2].min()
    ground = shapes["ground"].bbox()
    assert ground.min.z == pytest.approx(lowest, abs=1e-5) and ground.max.z == pytest.approx(lowest, abs=1e-5)
    assert ground.max.x - ground.min.x > 4 * 0.5  # wider than the object
    # the object's reflectance is its linear vertex colour
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*(CENTRE + [2.0, 0.0, 0.0]).tolist()), mi.Vector3f(-1.0, 0.0, 0.0)))
    radius = np.linalg.norm(sphere.vertices - CENTRE, axis=1).mean()
    assert si.is_valid()[0] and si.t[0] == pytest.approx(2.0 - radius, abs=0.01)  # the sphere, not the ground
    albedo = np.asarray(si.bsdf().eval_diffuse_reflectance(si)).ravel()
    nearest = np.argmin(np.linalg.norm(sphere.vertices - np.asarray(si.p).ravel(), axis=1))
    np.testing.assert_allclose(albedo, srgb_to_linear(sphere.colors[nearest]), atol=0.05)
    # the sky is brighter towards up than below the horizon
    sky = next(e for e in scene.emitters() if e.id() == "sky")
    look = dr.zeros(mi.SurfaceInteraction3f)
    radiance = []
    for direction in (up, -up):
        look.wi = mi.Vector3f(*(-direction).tolist())  # an environment's eval looks along -wi
        radiance.append(np.asarray(sky.eval(look)).mean())
    assert radiance[0] > 2 * radiance[1]
    image = np.asarray(mi.render(scene))
    assert image.shape == (32, 32, 3) and np.isfinite(image).all() and image.mean() > 0.05


def test_a_file_export_did_not_write_is_never_replaced(sphere, tmp_path):
    mine = tmp_path / "mine.ply"
    mine.write_text("ply\nsomebody's scan\n")
    with pytest.raises(InputError, match="was not written by radiance export"):
        check_file_target(mine, (".ply",), "--mesh")
    with pytest.raises(InputError, match=r"unknown extension '\.stl'"):
        check_file_target(tmp_path / "m.stl", (".ply", ".obj"), "--mesh")
    ours = tmp_path / "ours.glb"
    write_mesh(sphere, ours)
    assert check_file_target(ours, (".glb",), "--mesh") == ours


def test_a_folder_holding_other_files_is_never_written_into(sphere, tmp_path):
    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"holds files radiance export did not write \(notes\.txt\)"):
        check_folder_target(folder, FILES, "--mitsuba")
    (folder / "notes.txt").unlink()
    (folder / "scene.xml").write_text("<scene/>")  # a user's scene.xml, without the mark
    with pytest.raises(InputError, match="did not write"):
        check_folder_target(folder, FILES, "--mitsuba")
    (folder / "file").write_text("")
    with pytest.raises(InputError, match="is a file"):
        check_folder_target(folder / "file", FILES, "--mitsuba")
