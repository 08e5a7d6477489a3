"""The README's three pictures of a fitted run's exports: mesh.png, mitsuba.png and viewer.png.

From the repository root (a few minutes on 2 cores; the viewer shot needs chromium and chromium-driver):
    .venv/bin/python scripts/readme_pictures.py RUN OUTDIR [--exports DIR]

RUN is a folder `radiance fit` wrote; OUTDIR receives the PNGs (docs/images for the README). DIR holds an
earlier `radiance export RUN --mesh DIR/mesh.ply --mitsuba DIR/mitsuba`; without it the script runs that
export into a temporary folder first.

All three look at the object from one viewpoint: between the run's first photo and the photo nearest it
(neither photo's own view), ELEVATION_DEG above the run's horizon.

- mesh.png: DIR/mesh.ply as the file holds it (8-bit sRGB vertex colours), rendered by Mitsuba as a
  diffuse surface under uniform white light, so each point shows its colour, darkened only where the mesh
  hides the light from itself;
- mitsuba.png: DIR/mitsuba/scene.xml loaded by Mitsuba, its object, ground and sky kept (its camera, the
  first photo's, is not used), with a sun and a mirror ball added beside the object;
- viewer.png: the page `radiance view RUN` serves (the same serving loop, on a thread) in headless
  Chromium, its camera moved to that viewpoint, once the field's full-size frame of it has arrived.
"""

from __future__ import annotations

import argparse
import base64
import io
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import PIL.Image  # before anything that may import pycolmap: Pillow's PNG encoder crashes when imported after it

from radiance import backend

WIDTH, HEIGHT = 480, 360  # pixels of each picture
MAX_BYTES = 150_000  # per PNG, so the README loads quickly
SPP = 64  # Mitsuba samples per pixel of mesh.png (direct light mostly: little noise)
MITSUBA_SPP = 256  # and of mitsuba.png (paths through the ground and the ball)
SUN = 1.5  # irradiance of the sun added to mitsuba.png, next to the sky's radiance of 0.5 to 1.2
EXPOSURE = 0.8  # mitsuba.png's scale before sRGB: the grey ground under sun and sky stays below white
BACKDROP = np.array([0.93, 0.93, 0.93])  # sRGB behind the mesh in mesh.png
FOV_Y_DEG = 35.0
ELEVATION_DEG = 30.0  # the pictures' camera above the run's horizon
FRAME_MARGIN = 1.15  # the object's bounding sphere fills 1 / FRAME_MARGIN of the picture's height
VIEWER_CSS = (720, 540)  # browser viewport; the shot is scaled down to WIDTH x HEIGHT
VIEWER_WAIT_S = 180.0  # longest wait for the viewer to start, and then for its frames to settle
VIEWER_SETTLE_S = 7.0  # after that frame is sent: shown, viser's page faded in (about 6 s in software WebGL)


def export(run: Path, folder: Path) -> None:
    """``radiance export RUN --mesh folder/mesh.ply --mitsuba folder/mitsuba`` in a child process; exit on
    failure."""
    code = "import sys; from radiance.cli import main; sys.exit(main(sys.argv[1:]))"
    done = subprocess.run([sys.executable, "-c", code, "export", str(run), "--mesh", str(folder / "mesh.ply"),
                           "--mitsuba", str(folder / "mitsuba")], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(done.stderr.strip() or f"radiance export {run} failed (exit {done.returncode})")
    print(done.stdout.strip())


def view_direction(run: Path, center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit direction from ``center`` towards the camera (3,), the run's up (3,)): between the run's first
    photo and the photo nearest it (so neither photo's own view), lowered or raised to ELEVATION_DEG above
    the run's horizon."""
    from radiance.export.fitted import load_fitted, scene_up

    fitted = load_fitted(run)
    up = np.asarray(scene_up(fitted), float)
    offsets = np.stack([c.center - center for c in fitted.scene.cameras])
    units = offsets / np.linalg.norm(offsets, axis=1, keepdims=True)
    nearest = int(np.argsort(np.linalg.norm(units - units[0], axis=1))[1]) if len(units) > 1 else 0
    level = units[0] + units[nearest]
    level -= (level @ up) * up
    level /= np.linalg.norm(level)
    elevation = math.radians(ELEVATION_DEG)
    return math.cos(elevation) * level + math.sin(elevation) * up, up


def framing(center: np.ndarray, radius: float, direction: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(4, 4) world_from_cam (OpenCV axes) looking at ``center`` from along ``direction``, ``up`` on top, back
    far enough that a sphere of ``radius`` fills 1 / FRAME_MARGIN of the picture's height."""
    from radiance.camera import look_at

    distance = FRAME_MARGIN * radius / math.sin(math.radians(FOV_Y_DEG) / 2)
    return look_at(center + distance * direction, center, up)


def sensor(world_from_cam: np.ndarray, spp: int = SPP) -> dict:
    """Mitsuba perspective sensor dict of a WIDTH x HEIGHT, FOV_Y_DEG camera at ``world_from_cam`` (OpenCV)."""
    import mitsuba as mi

    from radiance.camera import MITSUBA_FROM_OPENCV

    return {"type": "perspective", "fov": FOV_Y_DEG, "fov_axis": "y",
            "to_world": mi.ScalarTransform4f(world_from_cam @ MITSUBA_FROM_OPENCV),
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": WIDTH, "height": HEIGHT, "pixel_format": "rgba"}}


def png_bytes(image: PIL.Image.Image) -> bytes:
    """PNG bytes of an RGB ``image``: full colour when that stays within MAX_BYTES, else 256 colours
    (median cut; textured renders shrink to about half, and look the same at this size)."""
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    if buf.tell() > MAX_BYTES:
        buf = io.BytesIO()
        image.quantize(256, method=PIL.Image.Quantize.MEDIANCUT).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def srgb_png(rgb: np.ndarray) -> bytes:
    """png_bytes of an (H, W, 3) sRGB float image in [0, 1]."""
    from radiance.images import to_uint8

    return png_bytes(PIL.Image.fromarray(to_uint8(rgb)))


def mesh_picture(mesh_path: Path, world_from_cam: np.ndarray) -> bytes:
    """mesh.png (see the module docstring) of the mesh file ``mesh_path``."""
    import mitsuba as mi
    import trimesh

    from radiance.images import linear_to_srgb, srgb_to_linear

    tm = trimesh.load(mesh_path, process=False)
    mesh = mi.Mesh("object", len(tm.vertices), len(tm.faces), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ravel(tm.vertices).astype(np.float32))
    params["faces"] = mi.UInt32(np.ravel(tm.faces).astype(np.uint32))
    params["vertex_normals"] = mi.Float(np.ravel(tm.vertex_normals).astype(np.float32))
    params.update()
    linear = srgb_to_linear(np.asarray(tm.visual.vertex_colors)[:, :3] / 255.0)  # the file's colours are sRGB
    mesh.add_attribute("vertex_color", 3, mi.Float(np.ravel(linear).astype(np.float32)))
    mesh.set_bsdf(mi.load_dict({"type": "diffuse", "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}}))
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "path", "max_depth": 4, "hide_emitters": True},
                          "light": {"type": "constant", "radiance": 1.0}, "object": mesh,
                          "sensor": sensor(world_from_cam)})
    rgba = np.asarray(mi.render(scene))
    alpha = np.clip(rgba[..., 3:4], 0.0, 1.0)
    # A diffuse surface under radiance 1 from every direction reflects its albedo: the rendered value is the
    # vertex colour (linear), back to sRGB for the picture, over a light backdrop.
    return srgb_png(alpha * linear_to_srgb(rgba[..., :3]) + (1 - alpha) * BACKDROP)


def mitsuba_picture(scene_xml: Path, direction: np.ndarray, up: np.ndarray) -> bytes:
    """mitsuba.png (see the module docstring) of the exported ``scene_xml``, seen from along ``direction``."""
    import mitsuba as mi

    from radiance.images import linear_to_srgb

    exported = mi.load_file(str(scene_xml))
    parts = {s.id(): s for s in exported.shapes()}
    parts.update({e.id(): e for e in exported.emitters()})
    vertices = np.asarray(mi.traverse(parts["object"])["vertex_positions"]).reshape(-1, 3)
    center = 0.5 * (vertices.min(0) + vertices.max(0))
    radius = float(np.linalg.norm(vertices - center, axis=1).max())
    ground = float(np.array(parts["ground"].bbox().center()) @ up)
    # a mirror ball a quarter of the object's size on the ground, just right of the object as the camera sees it
    right = np.cross(-direction, up)
    right /= np.linalg.norm(right)
    across = (vertices - center) @ right  # the object's extent from left to right in the picture
    ball = 0.25 * radius
    ball_center = center + (across.max() + 1.5 * ball) * right
    ball_center += (ground + ball - ball_center @ up) * up
    left, right_end = center + across.min() * right, ball_center + ball * right
    # the picture is 4:3, framing fits a sphere in its height: the pair's half width times 3/4, or the object
    world_from_cam = framing(0.5 * (left + right_end), max(0.375 * float(np.linalg.norm(right_end - left)),
                                                           0.8 * radius), direction, up)
    sun = up + 0.7 * right + 0.4 * direction  # from high up, the right and in front: shadows fall back left
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 6},
        "object": parts["object"], "ground": parts["ground"], "sky": parts["sky"],
        "sun": {"type": "directional", "direction": (-sun / np.linalg.norm(sun)).tolist(), "irradiance": SUN},
        "ball": {"type": "sphere", "center": ball_center.tolist(), "radius": ball,
                 "bsdf": {"type": "conductor", "material": "Al"}},
        "sensor": sensor(world_from_cam, MITSUBA_SPP)})
    rgb = np.asarray(mi.render(scene))[..., :3]
    return srgb_png(linear_to_srgb(EXPOSURE * rgb))


def chromium(width: int, height: int, profile: str):
    """Headless Chromium (a Selenium WebDriver, the system's chromedriver, offline) with a ``width`` x
    ``height`` viewport and the profile folder ``profile``."""
    os.environ.setdefault("SE_OFFLINE", "true")  # Selenium Manager never runs: the driver's path is given
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                 f"--window-size={width},{height}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options, service=Service(shutil.which("chromedriver")))
    driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                                   "deviceScaleFactor": 1, "mobile": False})
    return driver


def settled(viewer, eye: np.ndarray) -> bool:
    """Whether a browser of ``viewer`` has reported its camera at ``eye`` and shows that camera's full-size
    frame, sent VIEWER_SETTLE_S ago or more. Its Schedule (radiance.view.frames: the latest camera and the
    frame last sent) is the viewer's own record; the frames' count alone is no guide, as a browser reports a
    few cameras before it settles on the one it was given."""
    now = time.perf_counter()
    for schedule in viewer.schedules():
        shown = schedule.shown
        if (shown is not None and schedule.view == shown.view and shown.long_side == viewer.res
                and np.allclose(shown.view.position, eye, atol=1e-3) and viewer.sent
                and now - viewer.sent[-1].sent_at > VIEWER_SETTLE_S):
            return True
    return False


def viewer_picture(run: Path, eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> bytes:
    """viewer.png: what ``radiance view RUN`` serves (radiance.view.serve.serve_run, on a thread as the tests
    run it) in headless Chromium, its camera moved to ``eye`` looking at ``target`` (world points), ``up`` on
    top, FOV_Y_DEG, once the page has its first frame (as a user orbiting there would), and shot when it shows
    that camera's full frame (``settled``), viser's notices (a warning about software WebGL) hidden, scaled
    to WIDTH x HEIGHT."""
    import threading

    from radiance.export.fitted import load_fitted
    from radiance.view.serve import serve_run
    from radiance.view.viewer import Viewer

    stop, ready = threading.Event(), threading.Event()
    profile = tempfile.mkdtemp(prefix="readme-chromium-")
    with Viewer(port=0, res=VIEWER_CSS[0]) as viewer:
        server = threading.Thread(target=serve_run, args=(viewer, load_fitted(run), stop.is_set, ready))
        server.start()
        try:
            if not ready.wait(VIEWER_WAIT_S):
                sys.exit("the viewer did not start")
            driver = chromium(*VIEWER_CSS, profile)
            try:
                driver.get(viewer.url)
                end = time.monotonic() + VIEWER_WAIT_S
                while not viewer.sent and time.monotonic() < end:
                    time.sleep(0.2)
                if viewer.sent:
                    camera = viewer.server.get_clients()[viewer.sent[0].client_id].camera
                    camera.fov = math.radians(FOV_Y_DEG)
                    camera.up_direction = tuple(up)
                    camera.position = tuple(eye)
                    camera.look_at = tuple(target)
                while not settled(viewer, eye) and time.monotonic() < end:
                    time.sleep(0.2)
                shown = settled(viewer, eye)
                driver.execute_script("document.querySelectorAll('[role=alert]').forEach(e => e.remove())")
                time.sleep(0.5)
                shot = base64.b64decode(driver.execute_cdp_cmd("Page.captureScreenshot", {"format": "png"})["data"])
            finally:
                driver.quit()
        finally:
            stop.set()
            server.join(60)
            shutil.rmtree(profile, ignore_errors=True)
    if not shown:
        sys.exit(f"the viewer sent no full frame of the asked camera within {VIEWER_WAIT_S:.0f} s")
    with PIL.Image.open(io.BytesIO(shot)) as im:
        return png_bytes(im.convert("RGB").resize((WIDTH, HEIGHT), PIL.Image.LANCZOS))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="run folder written by radiance fit")
    parser.add_argument("outdir", type=Path, help="folder for mesh.png, mitsuba.png, viewer.png")
    parser.add_argument("--exports", type=Path, help="folder of an earlier export (mesh.ply, mitsuba/)")
    args = parser.parse_args()
    backend.use_variant("cpu")
    import trimesh

    args.outdir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="readme-exports-") as tmp:
        exports = args.exports
        if exports is None:
            exports = Path(tmp)
            export(args.run, exports)
        vertices = np.asarray(trimesh.load(exports / "mesh.ply", process=False).vertices)
        center = 0.5 * (vertices.min(0) + vertices.max(0))
        direction, up = view_direction(args.run, center)
        mesh_view = framing(center, float(np.linalg.norm(vertices - center, axis=1).max()), direction, up)
        pictures = {"mesh.png": lambda: mesh_picture(exports / "mesh.ply", mesh_view),
                    "mitsuba.png": lambda: mitsuba_picture(exports / "mitsuba" / "scene.xml", direction, up),
                    "viewer.png": lambda: viewer_picture(args.run, mesh_view[:3, 3], center, up)}
        for name, make in pictures.items():
            start = time.perf_counter()
            data = make()
            (args.outdir / name).write_bytes(data)
            print(f"{args.outdir / name}: {len(data) // 1024} KB, {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
