"""Accuracy of ``radiance export --mesh`` against the true surface of the object scenes (table, glossy, thin).

For each scene: ``radiance synth`` (hemisphere rig), ``radiance fit`` (default preset), ``radiance export
--mesh``; then points on the true surface and on the exported mesh, and their distances.

The points: both surfaces are ray cast with Mitsuba from the same PROBE views (a hemisphere rig like the
training one, other seeds) through every pixel centre, and the first hits kept. Ray casting keeps only the
visible surface, which is all a fit can recover: a slab's underside or the inside of a vase never reaches a
photo, and points sampled on the whole true shape (mi.Shape.sample_position) would count them as misses.
Casting the exported mesh with the same rays keeps the comparison symmetric.

Printed per scene (distances in world units and in % of the true visible surface's bounding-box diagonal):
accuracy (mean distance of mesh points to the truth), completeness (truth to mesh), Chamfer = their mean
(symmetric), and the F-score at 1% of the diagonal (precision: mesh points within it of the truth; recall:
truth points within it of the mesh). Target on ``table``: Chamfer <= 1% of the diagonal at full size.

Full size takes long on 2 cores (a fit of ~12 minutes per scene); --res, --views and --epochs make it
small, and --run SCENE=RUN scores a run already fitted (by benchmarks/fit_speed.py, say) instead of
synthesising and fitting one. From the repository root:
    nice -n 10 .venv/bin/python -m benchmarks.mesh_accuracy [--scenes table glossy thin] [--res 200]
        [--views 100] [--epochs N] [--run table=out/bench/fit_table] [--out DIR]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from radiance import backend

SCENES = ("table", "glossy", "thin")
PROBE_SEED = 1001  # probe views: another seed than any dataset's
MAX_POINTS = 200_000  # per cloud, subsampled evenly (the KD-tree queries stay a few seconds)
F_FRACTION = 0.01


def radiance(*args: str) -> None:
    """Run one ``radiance`` command in a child process (from the repository root); exit on failure."""
    done = subprocess.run([sys.executable, "-m", "radiance.cli", *args], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"radiance {' '.join(args)} failed:\n{done.stderr.strip()}")


def first_hits(scene, cams) -> np.ndarray:
    """(P, 3) float64 world points where the rays through every pixel centre of ``cams`` first hit ``scene``."""
    import mitsuba as mi

    from radiance.render.image import camera_rays

    hits = []
    for cam in cams:
        o, d = camera_rays(cam)
        si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*o.T), mi.Vector3f(*d.T)))
        valid = np.asarray(si.is_valid())
        hits.append(np.asarray(si.p).T[valid])
    return np.concatenate(hits).astype(np.float64)


def mesh_scene(path: Path):
    """Mitsuba scene of the triangle mesh file ``path`` (read with trimesh)."""
    import mitsuba as mi
    import trimesh

    tm = trimesh.load(path, force="mesh", process=False)
    mesh = mi.Mesh("exported", len(tm.vertices), len(tm.faces))
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.asarray(tm.vertices, np.float32).ravel())
    params["faces"] = mi.UInt32(np.asarray(tm.faces, np.uint32).ravel())
    params.update()
    return mi.load_dict({"type": "scene", "mesh": mesh})


def subsample(points: np.ndarray) -> np.ndarray:
    step = max(1, len(points) // MAX_POINTS)
    return points[::step]


def surface_scores(mesh_points: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Accuracy, completeness, Chamfer (world units), diagonal, precision, recall and F-score at
    F_FRACTION of the truth's bounding-box diagonal, from (P, 3) and (Q, 3) world points."""
    from scipy.spatial import cKDTree

    diag = float(np.linalg.norm(truth.max(0) - truth.min(0)))
    to_truth = cKDTree(truth).query(mesh_points)[0]
    to_mesh = cKDTree(mesh_points).query(truth)[0]
    tau = F_FRACTION * diag
    precision, recall = float((to_truth < tau).mean()), float((to_mesh < tau).mean())
    f_score = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    acc, comp = float(to_truth.mean()), float(to_mesh.mean())
    return {"accuracy": acc, "completeness": comp, "chamfer": 0.5 * (acc + comp), "diag": diag,
            "precision": precision, "recall": recall, "f_score": f_score}


def truth_and_mesh_points(name: str, mesh_path: Path, probe_views: int, probe_res: int) -> tuple[np.ndarray, np.ndarray]:
    """(mesh points, truth points) seen from the probe views of scene ``name`` (see the module docstring)."""
    import mitsuba as mi

    from radiance import synth
    from scenes import SCENES

    spec = SCENES[name]
    cams = [cam for cam, _ in synth.make_views(spec, "hemisphere", probe_views, 0, probe_res, PROBE_SEED).values()]
    truth = first_hits(mi.load_dict(spec.build()), cams)
    return subsample(first_hits(mesh_scene(mesh_path), cams)), subsample(truth)


def measure(name: str, work: Path, args) -> str:
    """Synth, fit, export and score one scene; returns its result line."""
    data, run, mesh_path = work / name / "data", work / name / "run", work / name / "mesh.ply"
    t0 = time.perf_counter()
    fitted = dict(args.run).get(name)
    if fitted is None:
        radiance("synth", name, str(data), "--views", str(args.views), "--res", str(args.res))
        epochs = ("--epochs", str(args.epochs)) if args.epochs else ()
        radiance("fit", str(data), "--out", str(run), *epochs, "--no-progress")
    else:
        run = fitted
    mesh_path.parent.mkdir(parents=True, exist_ok=True)
    radiance("export", str(run), "--mesh", str(mesh_path))
    mesh_points, truth = truth_and_mesh_points(name, mesh_path, args.probe_views, args.probe_res)
    s = surface_scores(mesh_points, truth)
    pct = 100.0 / s["diag"]
    what = f"run {run}" if fitted else f"{args.views} views {args.res}px {args.epochs or 'default'} epochs"
    return (f"{name:7s} {what}: accuracy {s['accuracy']:.4f} "
            f"({s['accuracy'] * pct:.2f}%), completeness {s['completeness']:.4f} ({s['completeness'] * pct:.2f}%), "
            f"Chamfer {s['chamfer']:.4f} = {s['chamfer'] * pct:.2f}% of diagonal {s['diag']:.3f}; F-score@1% "
            f"{s['f_score']:.3f} (precision {s['precision']:.3f}, recall {s['recall']:.3f}); "
            f"{time.perf_counter() - t0:.0f} s")


def scene_run(text: str) -> tuple[str, Path]:
    """``SCENE=RUN`` of --run, as (scene, run folder)."""
    name, sep, run = text.partition("=")
    if not sep or name not in SCENES or not (Path(run) / "config.json").is_file():
        raise argparse.ArgumentTypeError(f"{text}: want SCENE=RUN, SCENE one of {', '.join(SCENES)} and RUN "
                                         "a fitted run")
    return name, Path(run)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="*", default=list(SCENES), choices=SCENES)
    p.add_argument("--res", type=int, default=200, help="dataset image size (default 200)")
    p.add_argument("--views", type=int, default=100, help="training views (default 100)")
    p.add_argument("--epochs", type=int, default=0, help="fit epochs (default: the fit's own schedule)")
    p.add_argument("--run", type=scene_run, action="append", default=[], metavar="SCENE=RUN",
                   help="score this fitted run of SCENE instead of fitting one (repeatable)")
    p.add_argument("--probe-views", type=int, default=50, help="views the surfaces are ray cast from (default 50)")
    p.add_argument("--probe-res", type=int, default=128, help="their size in pixels (default 128)")
    p.add_argument("--out", type=Path, help="keep datasets, runs and meshes here (default: a temporary folder)")
    args = p.parse_args()
    backend.use_variant("cpu")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.out or Path(tmp)
        for name in args.scenes:
            print(measure(name, work, args), flush=True)


if __name__ == "__main__":
    main()
