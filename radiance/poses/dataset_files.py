"""Writing the posed dataset into SCENE: scene/sparse/0 (PINHOLE) and scene/images (undistorted,
registered photos only), then images_{2,4,8} (PNG), poses_bounds.npy (LLFF) and transforms.json.

Each folder and file is built under a temporary name and renamed into place, so a failure (a full disk)
leaves no half-written output and no temporary file. The pose files name images: they are removed
before images/ is replaced and written last, so none ever names an image that is not there.
"""

from __future__ import annotations

import json
import shutil
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import PIL.Image

from radiance.files import atomic_path, os_error, write_text
from radiance.poses.model import SparseModel
from radiance.poses.scene_folder import DOWNSCALES
from radiance.poses.stage_runner import run_stage

POSE_FILES = ("poses_bounds.npy", "transforms.json")
MODEL_FILES = ("cameras.bin", "images.bin", "points3D.bin")


def install_model(model_dir: str, image_dir: Path, scene: Path, work: Path, in_place: bool,
                  num_threads: int, n: int) -> None:
    """Undistort the chosen model to PINHOLE into scene/images and scene/sparse/0 (registered only).

    In place (the photos are scene/images) the model's SIMPLE_PINHOLE cameras need no undistortion: its
    files are copied. work: SCENE/colmap, where COLMAP writes before the results are moved into SCENE.
    """
    for f in POSE_FILES:  # they describe the model being replaced
        (scene / f).unlink(missing_ok=True)
    out = work / "undistorted"
    shutil.rmtree(out, ignore_errors=True)
    try:
        if in_place:
            (out / "sparse").mkdir(parents=True)
            for f in MODEL_FILES:
                shutil.copyfile(Path(model_dir) / f, out / "sparse" / f)
        else:
            run_stage("undistort", {"out": str(out), "model": model_dir, "image_dir": str(image_dir),
                                    "num_threads": num_threads}, work, n)
        (out / "scene_sparse").mkdir()
        (out / "sparse").rename(out / "scene_sparse" / "0")
        _replace_folder(out / "scene_sparse", scene / "sparse")
        if not in_place:
            _replace_folder(out / "images", scene / "images")
    except OSError as exc:
        raise os_error(exc, exc.filename or scene) from None
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _replace_folder(new: Path, dst: Path) -> None:
    """Put folder ``new`` at ``dst`` (same file system), the old ``dst`` removed."""
    if dst.is_dir() and not dst.is_symlink():
        shutil.rmtree(dst)
    elif dst.exists() or dst.is_symlink():
        dst.unlink()
    new.rename(dst)


def write_outputs(scene: Path, model: SparseModel, rows: np.ndarray) -> None:
    """images_{2,4,8} (PNG), poses_bounds.npy (``rows``, (N, 17)) and transforms.json of ``model``."""
    from radiance.camera import to_transforms

    for f in (*POSE_FILES, *(f"images_{f}" for f in DOWNSCALES)):  # no mix of old and new on failure
        if (scene / f).is_dir():
            shutil.rmtree(scene / f)
        else:
            (scene / f).unlink(missing_ok=True)
    with ExitStack() as stack:  # all three folders renamed into place together, or none
        folders = {f: stack.enter_context(atomic_path(scene / f"images_{f}")) for f in DOWNSCALES}
        for tmp in folders.values():
            tmp.mkdir()
        for name in model.names:  # PNG like LLFF's `mogrify -format png`; level 3 encodes fastest here
            with PIL.Image.open(scene / "images" / name) as im:
                im = im.convert("RGB")
                for f, tmp in folders.items():
                    png = Path(name).stem + ".png"
                    try:
                        im.resize((im.width // f, im.height // f), PIL.Image.LANCZOS).save(tmp / png,
                                                                                            compress_level=3)
                    except OSError as exc:
                        raise os_error(exc, scene / f"images_{f}" / png) from None
    with atomic_path(scene / "poses_bounds.npy") as tmp, open(tmp, "wb") as fh:
        np.save(fh, rows, allow_pickle=False)  # a file object: np.save would add .npy to the temporary name
    meta = to_transforms(model.cameras, [f"images/{n}" for n in model.names])
    write_text(scene / "transforms.json", json.dumps(meta, indent=1))
