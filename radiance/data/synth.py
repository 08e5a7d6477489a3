"""`radiance synth` folders: manifest.json (split, bbox, background), transforms.json (cameras),
images/*.png and poses_bounds.npy (near/far, rows sorted by name)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radiance.data.llff import check_bounds
from radiance.data.pixels import common_size
from radiance.data.plan import Plan
from radiance.data.readers import load_npy, read_json, why
from radiance.data.transforms import Frame, frame_camera, frame_list, lens_distortion
from radiance.errors import InputError

RERUN = "re-run `radiance synth`"


def scan_synth(root: Path, downscale: int) -> Plan:
    """Plan of a `radiance synth` folder: split and bbox from manifest.json, cameras from transforms.json."""
    mpath = root / "manifest.json"
    train_names, test_names, bbox, backdrop = _read_manifest(mpath)
    names = sorted(train_names + test_names)
    if len(set(names)) != len(names):
        raise InputError(f"{mpath}: train and test lists repeat or share names; {RERUN}")
    paths = [root / "images" / n for n in names]
    for p in paths:
        if not p.is_file():
            raise InputError(f"{p} is missing; {mpath.name} lists it ({RERUN})")
    tpath = root / "transforms.json"
    meta = read_json(tpath)
    by_path = {Path(str(f.get("file_path"))).as_posix(): (i, f)
               for i, f in enumerate(frame_list(tpath, meta)) if isinstance(f, dict)}
    size = common_size(paths)
    entries = []
    for n, p in zip(names, paths):
        if f"images/{n}" not in by_path:
            raise InputError(f"{tpath} has no frame for images/{n}; {RERUN}")
        i, frame = by_path[f"images/{n}"]
        entries.append(Frame(tpath, meta, i, frame, p))
    cams = [frame_camera(e, size) for e in entries]
    index = {n: i for i, n in enumerate(names)}
    train = np.sort(np.array([index[n] for n in train_names], dtype=np.int64))
    test = np.sort(np.array([index[n] for n in test_names], dtype=np.int64))
    bounds = _synth_bounds(root / "poses_bounds.npy", len(names))
    return Plan("synth", "manifest.json + transforms.json + images/", tuple(paths), tuple(names), tuple(cams),
                train, test, "from manifest.json", downscale, bbox, bounds, backdrop,
                distortion=lens_distortion(entries))


def _read_manifest(path: Path) -> tuple[list[str], list[str], np.ndarray, np.ndarray | None]:
    """(train names, test names, (2, 3) bbox, (3,) background or None) of a manifest.json; InputError."""
    manifest = read_json(path)
    try:
        train = [_png_name(n) for n in manifest["train"]]
        test = [_png_name(n) for n in manifest["test"]]
        bbox = np.asarray(manifest["bbox"], dtype=np.float64).reshape(2, 3)
        backdrop = manifest.get("background")
        backdrop = None if backdrop is None else np.asarray(backdrop, dtype=np.float64).reshape(3)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: {why(exc)}; {RERUN}") from None
    if not (np.all(np.isfinite(bbox)) and np.all(bbox[0] < bbox[1])):
        raise InputError(f"{path}: bbox {bbox.tolist()} is not a finite [min, max] box; {RERUN}")
    return train, test, bbox, backdrop


def _synth_bounds(path: Path, n: int) -> np.ndarray | None:
    """(n, 2) near/far from a synth folder's poses_bounds.npy (rows sorted by name), None if it is absent."""
    if not path.is_file():
        return None
    rows = load_npy(path)
    if rows.ndim != 2 or rows.shape[1] != 17 or len(rows) != n:
        raise InputError(f"{path} has shape {rows.shape} but manifest.json lists {n} images; "
                         f"expected ({n}, 17) ({RERUN})")
    bounds = rows[:, 15:17].astype(np.float64)
    check_bounds(path, bounds, RERUN)
    return bounds


def _png_name(name) -> str:
    """A manifest image name as its PNG file name ('r_000' and 'r_000.png' both give 'r_000.png').

    Names are plain file names in images/: one with a folder in it ('../x') could lead out of the dataset."""
    if not isinstance(name, str):
        raise TypeError(f"image names must be strings, got {name!r}")
    if Path(name).name != name or name in ("", ".", ".."):
        raise ValueError(f"image name {name!r} is not a plain file name in images/")
    return name if name.lower().endswith(".png") else name + ".png"
