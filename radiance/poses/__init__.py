"""Photos -> camera poses: ``run_poses`` (``radiance poses PHOTOS --out SCENE``) runs COLMAP and writes a
posed dataset folder; ``load_sparse_model`` reads a COLMAP model without pycolmap.

Modules: sfm (run_poses), options (PosesOptions), stage_chain (the COLMAP stages in order, bridged or
exhaustive where needed), photos (photo intake), video (a video's sharpest frames as photos), matching
(sequential or exhaustive), bridge (bridging a walk's gaps), loops (closing a walk's loops, matching across
its gaps under its poses), colmap_stages (the pycolmap calls, in a child process) and stage_runner (starting
them), cache (reusing finished stages), scene_folder (what SCENE may hold), dataset_files (writing it),
summary, model (reading a COLMAP model, pose math), alignment (scoring poses against ground truth).
"""

from radiance.poses.alignment import align_and_score, pose_errors
from radiance.poses.model import SparseModel, llff_poses_bounds, load_sparse_model, read_sparse_model
from radiance.poses.photos import list_photo_files
from radiance.poses.scene_folder import check_scene
from radiance.poses.options import PosesOptions
from radiance.poses.sfm import PosesResult, run_poses
from radiance.poses.summary import format_summary
from radiance.poses.video import VideoFrames, input_files, is_video

__all__ = ["PosesOptions", "PosesResult", "SparseModel", "VideoFrames", "align_and_score", "check_scene",
           "format_summary", "input_files", "is_video", "list_photo_files", "llff_poses_bounds", "load_sparse_model",
           "pose_errors", "read_sparse_model", "run_poses"]
