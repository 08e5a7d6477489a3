"""The settings of ``radiance poses`` (``PosesOptions``), in a module of their own: the stages and the
command line read them, and sfm (which runs them) builds on those stages."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PosesOptions:
    """Settings of ``run_poses``. max_size: longest side (px) SIFT sees; overlap: sequential window.

    Defaults measured on the beer walk (benchmarks/poses_speed.py, 2 shared cores): every size from 640 to
    1600 px registers all 71 frames without a fold when matching is sequential; the time falls from ~98 s
    (1600) to ~67 s (1024), ~46 s (800) and ~32 s (640), while the poses drift from the full-resolution
    solution by a median 0.35 deg / 0.6% (1024), 0.55 deg / 1.0% (800) and 0.72 deg / 1.5% (640). 1024 is
    the fastest size that stays within the project's own accuracy bar (0.5 deg, 1%) of full resolution.
    8192 features is COLMAP's default and rarely binds at 1024 px (4096 was no faster).
    guided: exhaustive matching (unordered photo sets) is COLMAP's guided matching: a pair whose geometry
    passed verification is matched again under that geometry, which keeps matches the ratio test threw
    away. The lowest views of the rendered thin scene, 24-29 degrees from their nearest views, register
    only with it (benchmarks/poses_accuracy.py). The price, on the rendered table (60 views, all register
    either way): matching 79 s against 42 s, median error 0.12 deg / 0.28% against 0.06 deg / 0.13% (looser
    matches: 0.78 against 0.35 px reprojection error). Sequences (frames of a walk) are never guided: on the
    beer walk it added 24% to the time and points on the repeating floor tiles that pulled the near bound
    from 2.5 to 0.66 units, and neighbouring frames need no help.
    """

    matcher: str = "auto"  # auto | exhaustive | sequential
    guided: bool = True
    max_size: int = 1024
    max_features: int = 8192
    single_camera: bool = True
    force: bool = False
    overlap: int = 10
    num_threads: int = -1
    seed: int = 0
    video_frames: int = 80  # a video in: the sharpest frame of each of this many even windows is kept
