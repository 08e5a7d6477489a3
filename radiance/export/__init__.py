"""Exports of a fitted run for other tools (``radiance export``): an isosurface mesh (PLY, OBJ, glTF), a
point cloud, a Mitsuba scene of the object to relight, and camera files (transforms.json, COLMAP text).

Modules: fitted (the one door into a fitted run), surface (marching cubes of the density), mesh (mesh and
point files), mitsuba_scene, cameras (transforms.json and COLMAP), outputs (what export may overwrite), run
(export_run: checks, then the outputs).
"""

from radiance.export.fitted import Fitted, load_fitted
from radiance.export.run import export_run
from radiance.export.surface import Surface, extract_surface

__all__ = ["Fitted", "Surface", "export_run", "extract_surface", "load_fitted"]
