"""``radiance export RUN``: a fitted run's mesh, points, Mitsuba scene and camera files (radiance.export)."""

from __future__ import annotations

from radiance.cli.commands import DEVICES
from radiance.cli.flags import arg_type
from radiance.export.surface import MIN_COMPONENT
from radiance.settings import positive_float, positive_int, weight


def fraction(text: str) -> float:
    """A number in [0, 1]."""
    value = weight(text)
    if value > 1:
        raise ValueError(f"must be a fraction between 0 and 1, got {text}")
    return value


def lattice_points(text: str) -> int:
    """An integer >= 4 (marching cubes needs a few lattice points along every axis)."""
    value = positive_int(text)
    if value < 4:
        raise ValueError(f"must be at least 4, got {text}")
    return value


def add_export(sub):
    p = sub.add_parser("export", help="a fitted run as files other tools load: mesh, points, Mitsuba scene, "
                                      "transforms.json, COLMAP model")
    p.add_argument("run", help="run folder written by radiance fit")
    p.add_argument("--epoch", type=arg_type(positive_int), help="checkpoint epoch (default: the newest)")
    p.add_argument("--mesh", metavar="OUT.{ply,obj,glb}", help="isosurface of the density, world units, vertex "
                                                               "colours as seen from outside")
    p.add_argument("--points", metavar="OUT.ply", help="the dataset's sparse COLMAP points, else the surface's "
                                                       "vertices")
    p.add_argument("--mitsuba", metavar="DIR", help="Mitsuba scene: DIR/scene.xml with the mesh (DIR/object.ply), "
                                                    "a ground plane and a sky to relight it")
    p.add_argument("--transforms", metavar="OUT.json", help="transforms.json for instant-ngp / nerfstudio (the "
                                                            "scene moved into [-1, 1]^3, the move recorded)")
    p.add_argument("--colmap", metavar="DIR", help="COLMAP text model (cameras.txt, images.txt, points3D.txt)")
    p.add_argument("--level", type=arg_type(positive_float), metavar="SIGMA",
                   help="density of the isosurface, per world unit (default: where one march step has opacity "
                        "0.05, -ln(0.95) / step)")
    p.add_argument("--min-component", type=arg_type(fraction), default=MIN_COMPONENT, metavar="F",
                   help="drop mesh pieces whose bounding box's diagonal is under F times the largest piece's "
                        f"(floaters; default {MIN_COMPONENT:g})")
    p.add_argument("--mesh-res", type=arg_type(lattice_points), metavar="N",
                   help="lattice points along the box's longest axis (default twice the grid's cells)")
    p.add_argument("--device", choices=DEVICES, default="cpu", help="device to evaluate the field on (default cpu)")


def cmd_export(args) -> int:
    from radiance import backend

    backend.use_variant(args.device)
    from radiance.export import export_run

    lines = export_run(args.run, epoch=args.epoch, mesh_out=args.mesh, points=args.points, mitsuba=args.mitsuba,
                       transforms=args.transforms, colmap=args.colmap, level=args.level,
                       min_component=args.min_component, mesh_res=args.mesh_res)
    for line in lines:
        print(line)
    return 0
