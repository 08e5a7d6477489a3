"""Scoring estimated camera poses against ground truth: a similarity alignment (Umeyama) of the camera
centres, then per-camera rotation and centre errors. Used by the accuracy benchmark and tests."""

from __future__ import annotations

import numpy as np

from radiance.camera import Camera
from radiance.errors import InputError
from radiance.poses.model import rotation_angle_deg


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R (3, 3), t (3,)) minimising sum |dst - (s R src + t)|^2 (Umeyama 1991).

    src, dst: (N, 3) float64 corresponding points, N >= 3 and not collinear.
    """
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:  # keep a proper rotation, not a reflection
        sign[2, 2] = -1.0
    r = u @ sign @ vt
    var_s = (xs ** 2).sum() / len(src)
    s = float(np.trace(np.diag(d) @ sign) / var_s)
    return s, r, mu_d - s * r @ mu_s


def pose_errors(estimated: list[Camera], truth: list[Camera]) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-camera rotation error (deg) and centre error (world units of ``truth``) after aligning
    ``estimated`` to ``truth`` with a similarity (Umeyama on the camera centres).

    The alignment is refitted twice on the cameras whose centre error is within 3x the median (at least
    1e-9 of the scale), so one misplaced camera cannot tilt the frame the others are scored in; every
    camera's errors are still returned. Also returns the scale to quote centre errors against: the mean
    distance of the true cameras from their centroid.
    """
    c_est = np.stack([c.center for c in estimated])
    c_true = np.stack([c.center for c in truth])
    scale = float(np.linalg.norm(c_true - c_true.mean(0), axis=1).mean())
    keep = np.ones(len(c_est), dtype=bool)
    for _ in range(3):
        s, r, t = umeyama(c_est[keep], c_true[keep])
        centre_err = np.linalg.norm((s * c_est @ r.T + t) - c_true, axis=1)
        new_keep = centre_err <= max(3.0 * np.median(centre_err), 1e-9 * scale)
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    rot_err = np.array([rotation_angle_deg(r @ e.world_from_cam[:3, :3], g.world_from_cam[:3, :3])
                        for e, g in zip(estimated, truth)])
    return rot_err, centre_err, scale


def align_and_score(estimated: dict[str, Camera], truth: dict[str, Camera]) -> tuple[np.ndarray, np.ndarray, float]:
    """``pose_errors`` over the photos both dicts name (name -> Camera); InputError under 3 in common."""
    common = sorted(set(estimated) & set(truth))
    if len(common) < 3:
        raise InputError(f"only {len(common)} posed photos match ground-truth names; need 3 to align")
    return pose_errors([estimated[n] for n in common], [truth[n] for n in common])
