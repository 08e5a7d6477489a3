"""How many pixels one grid cell spans on a run's true surfaces: the box grid's cells on the surfaces inside
the box, the background grid's (and its detail grid's) cells on those beyond it.

Reads a fitted run of a `radiance synth` dataset: its depth maps (depth/<view>.exr) give each held-out
pixel's true surface point p; the next pixel's ray meets that surface about z / fx further along the
camera's x axis, and the field's own maps (VoxelField.unit, .outer_unit: the contraction) turn that step
into cells. Prints, per grid, the median and 10-90% range of pixels per cell over the held-out pixels, and
the share of pixels whose surface lies beyond the box. One cell per pixel or less can hold the photos'
detail; a cell over many pixels paints them one colour. Usage:

    .venv/bin/python benchmarks/background_footprint.py RUN
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    import OpenEXR

    from radiance import backend
    backend.use_variant("cpu")
    import mitsuba as mi

    from radiance.render.image import camera_rays
    from radiance.train.checkpoint_files import latest_epoch
    from radiance.train.run import load_run, restore_run

    run = Path(sys.argv[1])
    cfg, ds = load_run(run)
    if not (Path(cfg.data) / "depth").is_dir():
        sys.exit(f"{cfg.data}: no depth/ folder; this needs a `radiance synth` dataset (it writes true depth)")
    field = restore_run(run, cfg, ds, latest_epoch(run))[0]
    box_cells = np.array(field.shape[::-1], dtype=np.float64)  # x, y, z
    outer_cells = float(field.cfg.outer_res)
    box, outer = [], []
    for i in ds.test:
        cam = ds.cameras[i]
        with OpenEXR.File(str(Path(cfg.data) / "depth" / f"{Path(ds.names[i]).stem}.exr")) as f:
            z = np.asarray(f.channels()["Y"].pixels, dtype=np.float64).reshape(-1)
        o, d = camera_rays(cam)
        hit = z > 0
        t = z / (d @ cam.world_from_cam[:3, 2])
        p = (o + t[:, None] * d)[hit]
        step = (z[hit] / cam.fx)[:, None] * cam.world_from_cam[:3, 0]
        u0, u1 = (np.asarray(field.unit(mi.Point3f(q.T.astype(np.float32)))).T for q in (p, p + step))
        inside = np.all((u0 >= 0) & (u0 <= 1), axis=1)
        box.append(1.0 / np.linalg.norm((u1 - u0)[inside] * box_cells, axis=1))
        if outer_cells > 0:
            v0, v1 = (np.asarray(field.outer_unit(mi.Point3f(q[~inside].T.astype(np.float32)))).T
                      for q in (p, p + step))
            outer.append(1.0 / np.linalg.norm((v1 - v0) * outer_cells, axis=1))
    print(f"{run}: {len(ds.test)} held-out views of {ds.cameras[ds.test[0]].width}x{ds.cameras[ds.test[0]].height} "
          "px; pixels per cell on the true surfaces")
    grids = [("box grid", box, "x".join(str(n) for n in field.shape[::-1])),
             ("background grid", outer, f"{int(outer_cells)}^3")]
    if field.detail_res:  # its cells are the background grid's, detail_res / outer_res times finer
        grids.append(("detail grid", [s * outer_cells / field.detail_res for s in outer], f"{field.detail_res}^3"))
    for name, spans, res in grids:
        if spans:
            s = np.concatenate(spans)
            print(f"  {name:16s} ({res}): median {np.median(s):5.1f}, 10-90% {np.percentile(s, 10):5.1f}-"
                  f"{np.percentile(s, 90):5.1f}  ({len(s)} pixels)")
    n_box, n_outer = sum(map(len, box)), sum(map(len, outer))
    print(f"  surfaces beyond the box: {n_outer / max(n_box + n_outer, 1):.0%} of the held-out pixels that hit one")
    return 0


if __name__ == "__main__":
    sys.exit(main())
