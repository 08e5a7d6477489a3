"""Photos -> camera poses: ``run_poses`` (``radiance poses PHOTOS --out SCENE``) runs COLMAP and writes a
posed dataset folder; ``load_sparse_model`` reads a COLMAP model without pycolmap.

Modules: sfm (run_poses), photos (photo intake), matching (sequential or exhaustive), colmap_stages (the
pycolmap calls, in a child process) and stage_runner (starting them), cache (reusing finished stages),
scene_folder (what SCENE may hold), dataset_files (writing it), summary, model (reading a COLMAP model, pose
math), alignment (scoring poses against ground truth).
"""

from radiance.poses.alignment import align_and_score, pose_errors
from radiance.poses.model import SparseModel, llff_poses_bounds, load_sparse_model, read_sparse_model
from radiance.poses.photos import list_photo_files
from radiance.poses.scene_folder import check_scene
from radiance.poses.sfm import PosesOptions, PosesResult, run_poses
from radiance.poses.summary import format_summary

__all__ = ["PosesOptions", "PosesResult", "SparseModel", "align_and_score", "check_scene", "format_summary",
           "list_photo_files", "llff_poses_bounds", "load_sparse_model", "pose_errors", "read_sparse_model",
           "run_poses"]
