"""Scene: what a fit takes from its dataset besides the pixels, saved in every checkpoint so that a run
renders without its dataset folder; the world box to model and the background behind it.

A Scene has the Dataset's own field names (root, format, cameras, bbox, bounds, background, frame), so the
functions here, and the models' builders, take either.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import Camera
from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.frame import SceneFrame


@dataclass(frozen=True)
class Scene:
    """A capture without its images.

    root: the dataset folder; format: 'synth', 'llff', 'transforms' or 'colmap'; cameras: (N,) Camera of
    every photo, in the dataset's order (OpenCV axes, world units); bbox: (2, 3) float64 world [min, max] or
    None; bounds: (N, 2) float64 near/far per photo (world units) or None; background: (3,) float64 sRGB
    known to lie behind the scene, or None; frame: the scene frame, or None.
    """

    root: Path
    format: str
    cameras: tuple[Camera, ...]
    bbox: np.ndarray | None = None
    bounds: np.ndarray | None = None
    background: np.ndarray | None = None
    frame: SceneFrame | None = None


def scene_of(dataset) -> Scene:
    """The Scene of a Dataset (the same values, no images)."""
    return Scene(dataset.root, dataset.format, tuple(dataset.cameras), dataset.bbox, dataset.bounds,
                 dataset.background, dataset.frame)


def scene_box(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """World box to model: the scene's bbox, else a cube around where the cameras look.

    Without a bbox the centre is the least-squares point nearest every optical axis and the half-size
    half the median camera distance to it (a capture all around an object).
    """
    if scene.bbox is not None:
        return np.asarray(scene.bbox[0], float), np.asarray(scene.bbox[1], float)
    centers = np.stack([c.center for c in scene.cameras])
    axes = np.stack([c.world_from_cam[:3, 2] for c in scene.cameras])
    proj = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    if np.linalg.cond(proj.sum(0)) < 1e4:  # optical axes meet: an inward-facing capture
        center = np.linalg.solve(proj.sum(0), np.einsum("nij,nj->i", proj, centers))
        half = 0.5 * float(np.median(np.linalg.norm(centers - center, axis=1)))
        return center - half, center + half
    if scene.bounds is None:
        raise InputError(f"{scene.root}: the cameras all look one way and the dataset has no near/far bounds, "
                         "so no box can be placed; use a dataset with poses_bounds.npy or a COLMAP model")
    near, far = np.median(scene.bounds, axis=0)  # forward-facing: the box spans the depth range ahead
    center = centers.mean(axis=0) + axes.mean(axis=0) * 0.5 * (near + far)
    half = 0.5 * (far - near)
    return center - half, center + half


def resolve_background(cfg: RunConfig, scene: Scene) -> str | tuple[float, float, float]:
    """'learned' or a fixed sRGB colour, from cfg.fit.background ('auto' takes the scene's own)."""
    named = {"white": (1.0, 1.0, 1.0), "black": (0.0, 0.0, 0.0)}
    choice = cfg.fit.background
    if choice == "auto":
        own = scene.background
        return tuple(float(c) for c in own) if own is not None else "learned"
    if choice == "learned":
        return "learned"
    if choice not in named:
        raise InputError(f"unknown background {choice!r}; use auto, white, black or learned")
    return named[choice]


# ---------------------------------------------------------------- as plain arrays (checkpoints)

def text_array(text: str) -> np.ndarray:
    """UTF-8 bytes of ``text`` as a uint8 array (checkpoints hold numeric arrays only)."""
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8).copy()


def array_text(array: np.ndarray) -> str:
    """The text that text_array stored."""
    return bytes(np.asarray(array, dtype=np.uint8)).decode("utf-8")


def scene_state(scene: Scene) -> dict[str, np.ndarray]:
    """Plain numeric arrays that rebuild ``scene`` (scene_from_state); optional parts only when present."""
    cams = scene.cameras
    out = {"root": text_array(str(scene.root)), "format": text_array(scene.format),
           "world_from_cam": np.stack([c.world_from_cam for c in cams]),
           "intrinsics": np.array([[c.fx, c.fy, c.cx, c.cy] for c in cams], dtype=np.float64),
           "size": np.array([[c.width, c.height] for c in cams], dtype=np.int64)}
    for name in ("bbox", "bounds", "background"):
        if getattr(scene, name) is not None:
            out[name] = np.asarray(getattr(scene, name), dtype=np.float64)
    if scene.frame is not None:
        f = scene.frame
        out.update({"frame.center": f.center, "frame.radius": np.array(f.radius), "frame.up": f.up,
                    "frame.forward_facing": np.array(f.forward_facing)})
    return out


def scene_from_state(state: dict[str, np.ndarray]) -> Scene:
    """The Scene that scene_state wrote; KeyError naming a missing array."""
    cams = tuple(Camera(m, *(float(x) for x in k), int(s[0]), int(s[1]))
                 for m, k, s in zip(state["world_from_cam"], state["intrinsics"], state["size"]))
    frame = None
    if "frame.center" in state:
        frame = SceneFrame(state["frame.center"], float(state["frame.radius"]), state["frame.up"],
                           bool(state["frame.forward_facing"]))
    return Scene(Path(array_text(state["root"])), array_text(state["format"]), cams, state.get("bbox"),
                 state.get("bounds"), state.get("background"), frame)
