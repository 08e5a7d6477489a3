"""Which entries of SCENE (``radiance poses --out``) are radiance's own, and the checks, made before
anything is written, that keep it from writing anywhere else.

``radiance poses`` writes OUTPUTS (and, for a video, FRAMES) and nothing else into SCENE, and replaces them
only in a folder it marked as its own (SCENE/colmap/stages.json, written before anything else). So it refuses: an --out that
is the photo folder or inside it; photos inside an entry it rewrites (SCENE/colmap/..., SCENE/sparse/...;
SCENE/images itself is posed in place, left as it is); and an existing SCENE it did not mark that holds
other files (someone else's dataset, a home folder) -- with --force too, before deleting anything.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from radiance.errors import InputError
from radiance.files import check_writable, os_error, write_text
from radiance.poses.cache import STAGES_FILE

DOWNSCALES = (2, 4, 8)
OUTPUTS = ("colmap", "sparse", "images", *(f"images_{f}" for f in DOWNSCALES), "poses_bounds.npy",
           "transforms.json")
MARKER = Path("colmap") / STAGES_FILE
FRAMES = "frames"  # a video's frames (radiance.poses.video), kept over reruns, with FRAMES_INDEX
FRAMES_INDEX = Path(FRAMES) / "frames.json"
RUN_STATE = "run_state.json"  # `radiance run` records its stages in SCENE before it calls poses


def check_scene(photos_dir: Path, scene: Path) -> bool:
    """InputError unless ``radiance poses photos_dir --out scene`` may write scene; whether the photos
    are scene/images itself (posed in place). photos_dir may be a video (its frames go to SCENE/frames).
    Creates nothing."""
    photos_dir, keep = Path(photos_dir), set()
    if photos_dir.is_file():
        keep = _check_video(photos_dir, scene)
        photos_dir = scene / FRAMES
    in_place = _check_locations(photos_dir, scene)
    check_writable(scene, "--out")
    if scene.is_dir() and not (scene / MARKER).is_file():
        _check_unclaimed(photos_dir, scene, in_place, keep)
    return in_place


def _check_video(video: Path, scene: Path) -> set[str]:
    """Refuse a video inside what radiance rewrites (SCENE/frames, SCENE/colmap, ...) and a SCENE/frames
    radiance did not write; the entry of SCENE that holds the video, if any (an input to leave alone)."""
    v, out = video.resolve(), scene.resolve()
    top = v.relative_to(out).parts[0] if out in v.parents else None
    if top in (FRAMES, *OUTPUTS):
        raise InputError(f"{video} is inside {scene / top}, which radiance rewrites; move the video out of {scene} "
                         f"or choose another --out")
    frames = scene / FRAMES
    if (frames.exists() or frames.is_symlink()) and (frames.is_symlink() or not (scene / FRAMES_INDEX).is_file()):
        raise InputError(f"{frames} already exists and radiance did not write it; choose another --out")
    return {top} if top else set()


def _check_locations(photos_dir: Path, scene: Path) -> bool:
    """Refuse an output in the photo folder, or photos inside what radiance rewrites; in place or not."""
    photos, out = photos_dir.resolve(), scene.resolve()
    if out == photos or photos in out.parents:
        where = "is the photo folder" if out == photos else f"is inside the photo folder {photos_dir}"
        raise InputError(f"--out {scene} {where}; radiance poses never writes into its input: choose an "
                         f"--out outside {photos_dir}")
    if photos == (out / "images").resolve():  # SCENE/images itself, or a link to the photos
        return True
    if out in photos.parents:
        top = photos.relative_to(out).parts[0]
        if top in OUTPUTS:
            raise InputError(f"{photos_dir} is inside {scene / top}, which radiance poses rewrites; move the "
                             f"photos out of {scene} or choose another --out")
    return False


def _check_unclaimed(photos_dir: Path, scene: Path, in_place: bool, keep: set[str]) -> None:
    """Refuse an existing SCENE that radiance poses did not mark and that holds anything but the photos
    (and ``keep``)."""
    keep |= {RUN_STATE, "images"} if in_place else {RUN_STATE}
    photos, out = photos_dir.resolve(), scene.resolve()
    if out in photos.parents:  # SCENE/photos beside the outputs
        keep.add(photos.relative_to(out).parts[0])
    foreign = sorted(e.name for e in scene.iterdir() if not e.name.startswith(".") and e.name not in keep)
    if "images" in foreign and not in_place:
        raise InputError(f"{scene / 'images'} already exists and radiance poses did not write it; pick another "
                         f"--out, or pass {scene / 'images'} as PHOTOS to pose those photos in place")
    if foreign:
        shown = ", ".join(foreign[:3]) + (" ..." if len(foreign) > 3 else "")
        raise InputError(f"{scene} already holds files radiance poses did not write ({shown}); choose a new or "
                         f"empty --out (radiance poses replaces only what it wrote itself)")


def claim(scene: Path) -> None:
    """Mark ``scene`` as radiance poses' own (an empty SCENE/colmap/stages.json) before writing anything
    else there; on failure the folders it made are removed again, so a rerun is not refused."""
    if (scene / MARKER).is_file():
        return
    made = [d for d in [scene / MARKER.parent, scene, *scene.parents] if not d.exists()]
    try:
        (scene / MARKER.parent).mkdir(parents=True, exist_ok=True)
        write_text(scene / MARKER, "{}")
    except OSError as exc:
        _remove_empty(made)
        raise os_error(exc, scene / MARKER.parent) from None
    except InputError:
        _remove_empty(made)
        raise


def _remove_empty(folders: list[Path]) -> None:
    for d in folders:  # innermost first
        try:
            d.rmdir()
        except OSError:
            pass  # not empty, or already gone: not ours to clear


def clear_outputs(scene: Path, in_place: bool) -> None:
    """Delete every output of an earlier run (``--force``) in a scene radiance poses marked as its own;
    SCENE/images stays when it holds the photos (in place)."""
    if not (scene / MARKER).is_file():
        return  # nothing of ours (check_scene refused anything else)
    for name in OUTPUTS:
        path = scene / name
        if name == "images" and in_place:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
