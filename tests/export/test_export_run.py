"""``radiance export`` of a fitted table run: every output written and loadable, the mesh's silhouette
against the fit's own opacity from held-out cameras, and camera files read back to the run's cameras."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import mitsuba as mi
import numpy as np
import pytest
import trimesh

from radiance.cli import main
from radiance.data import load_dataset
from radiance.export import load_fitted
from radiance.export.cameras import original_pose
from radiance.export.outputs import written_by_export
from radiance.render.image import camera_rays, render_image

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def exported(table_run, capture, tmp_path_factory):
    """Every output of one ``radiance export`` of the run: {flag: path}; transforms.json beside the dataset."""
    out = tmp_path_factory.mktemp("exported")
    paths = {"--mesh": out / "table.glb", "--points": out / "points.ply", "--mitsuba": out / "mitsuba",
             "--transforms": capture.parent / "transforms.json", "--colmap": out / "colmap"}
    argv = ["export", str(table_run)] + [str(x) for flag, path in paths.items() for x in (flag, path)]
    assert main(argv) == 0
    return paths


def test_every_output_is_written_and_marked(exported, table_run):
    assert all(p.exists() for p in exported.values())
    mesh = trimesh.load(exported["--mesh"], force="mesh", process=False)
    assert len(mesh.faces) > 1000 and written_by_export(exported["--mesh"])
    box = np.array([[-1.0, -1.0, -0.6], [1.0, 1.0, 0.5]])  # the table scene's box, world units
    assert (mesh.vertices >= box[0] - 1e-6).all() and (mesh.vertices <= box[1] + 1e-6).all()
    extent = mesh.vertices.max(0) - mesh.vertices.min(0)
    assert (extent > 0.8 * (box[1] - box[0])).all()  # the slab spans the box: not just a fragment
    # a synth dataset has no sparse points: --points holds the surface's vertices
    assert len(trimesh.load(exported["--points"], process=False).vertices) == len(mesh.vertices)
    assert sorted(p.name for p in exported["--mitsuba"].iterdir()) == ["object.ply", "scene.xml", "sky.exr"]
    # a second export replaces its own files without complaint
    assert main(["export", str(table_run), "--mesh", str(exported["--mesh"])]) == 0


def test_mesh_silhouette_matches_the_fit_opacity_from_held_out_views(exported, table_run, capture):
    fitted = load_fitted(table_run)
    scene = mi.load_file(str(exported["--mitsuba"] / "scene.xml"))
    mesh_only = mi.load_dict({"type": "scene", "object": next(s for s in scene.shapes() if s.id() == "object")})
    ious = []
    for i in load_dataset(capture).test:
        cam = fitted.scene.cameras[i]
        _, _, opacity = render_image(fitted.field, cam, mi.Array3f(1.0, 1.0, 1.0), 8192)
        o, d = camera_rays(cam)
        hit = np.asarray(mesh_only.ray_intersect(mi.Ray3f(mi.Point3f(*o.T), mi.Vector3f(*d.T))).is_valid())
        hit, fit = hit.reshape(cam.height, cam.width), opacity > 0.5
        ious.append((hit & fit).sum() / (hit | fit).sum())
    assert min(ious) >= 0.9, ious


def test_transforms_json_loads_back_to_the_run_cameras(exported, table_run, capture):
    content = json.loads(exported["--transforms"].read_text())
    assert content["camera_model"] == "OPENCV" and content["aabb_scale"] == 1  # synth: known background
    applied, scale = np.asarray(content["applied_transform"]), content["applied_scale"]
    loaded = load_dataset(capture.parent)  # CAPTURE/transforms.json naming table/images/*.png
    assert loaded.format == "transforms"
    run_cams = dict(zip(load_dataset(capture).names, load_fitted(table_run).scene.cameras))
    assert len(loaded.cameras) == len(run_cams)
    for name, cam in zip(loaded.names, loaded.cameras):
        want = run_cams[name.removeprefix("table/images/")]
        np.testing.assert_allclose(original_pose(cam.world_from_cam, applied, scale)[:3, 3], want.center, atol=1e-5)
        assert np.allclose([cam.fx, cam.fy, cam.cx, cam.cy], [want.fx, want.fy, want.cx, want.cy])
        assert np.abs(cam.center).max() < 4  # moved next to the unit cube


def test_colmap_model_reads_back_in_pycolmap(exported, table_run, capture):
    script = ("import json, sys, pycolmap\nr = pycolmap.Reconstruction(sys.argv[1])\n"
              "print(json.dumps({im.name: [list(im.projection_center()), list(r.cameras[im.camera_id].params)] "
              "for im in r.images.values()}))")
    done = subprocess.run([sys.executable, "-c", script, str(exported["--colmap"])], capture_output=True, text=True,
                          check=True)  # a child process: pycolmap and Pillow do not share one safely
    model = json.loads(done.stdout)
    run_cams = dict(zip(load_dataset(capture).names, load_fitted(table_run).scene.cameras))
    assert sorted(model) == sorted(run_cams)
    for name, (centre, params) in model.items():
        cam = run_cams[name]
        np.testing.assert_allclose(centre, cam.center, atol=1e-6)
        np.testing.assert_allclose(params, [cam.fx, cam.fy, cam.cx, cam.cy])


def test_no_surface_at_a_level_above_the_field(exported, table_run, capsys):
    assert main(["export", str(table_run), "--mesh", str(exported["--mesh"]), "--level", "1e9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no surface at level 1e+09" in err[0] and "try --level" in err[0], err
    assert written_by_export(exported["--mesh"])  # the earlier mesh is still there, whole


def test_points_of_a_colmap_dataset_are_its_sparse_points(exported, table_run, capture, tmp_path):
    # the run's cameras as a COLMAP dataset with three sparse points: the exported text model plus points,
    # made binary by pycolmap (in a child process), beside a copy of the photos; a copy of the run reads it
    data = tmp_path / "colmap_data"
    shutil.copytree(capture / "images", data / "images")
    text = tmp_path / "text"
    shutil.copytree(exported["--colmap"], text)
    points = np.array([[0.1, 0.2, -0.3], [0.0, 0.0, 0.0], [-0.4, 0.5, 0.2]])
    (text / "points3D.txt").write_text("".join(f"{i + 1} {x} {y} {z} 128 128 128 0.0\n" for i, (x, y, z) in
                                               enumerate(points)))
    (data / "sparse" / "0").mkdir(parents=True)
    subprocess.run([sys.executable, "-c", "import sys, pycolmap; pycolmap.Reconstruction(sys.argv[1]).write(sys.argv[2])",
                    str(text), str(data / "sparse" / "0")], check=True, capture_output=True)
    run = tmp_path / "run"
    shutil.copytree(table_run, run)
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "data": str(data)}))
    assert main(["export", str(run), "--points", str(tmp_path / "sparse.ply")]) == 0
    np.testing.assert_allclose(sorted(trimesh.load(tmp_path / "sparse.ply").vertices.tolist()), sorted(points.tolist()),
                               atol=1e-6)
