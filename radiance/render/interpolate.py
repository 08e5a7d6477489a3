"""Smooth camera paths through key poses: positions on a Catmull-Rom spline, rotations by slerp.

Pure numpy. Poses are (4, 4) world_from_cam rigid transforms (any camera axes: interpolation keeps them);
each key pose has a knot, an increasing parameter value (its time, say); a path is sampled at evenly
spaced parameter values from the first knot to the last, so its first and last frames are the first and
last key poses, and a frame at a knot is that key pose.

Positions follow the non-uniform Catmull-Rom spline (Barry and Goldman's recursive form with the given
knots) through every key position; the ends get a mirrored phantom point, so the path starts and stops
heading straight for its neighbour. Rotations are slerped between the two key rotations around each
frame (quaternions, the shorter way round).
"""

from __future__ import annotations

import numpy as np


def quaternion(r: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation matrix (Shepperd's method)."""
    m = np.asarray(r, np.float64)
    t = np.trace(m)
    candidates = [t, m[0, 0], m[1, 1], m[2, 2]]
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2 * np.sqrt(1 + t)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i, j, l = k - 1, k % 3, (k + 1) % 3
        s = 2 * np.sqrt(1 + m[i, i] - m[j, j] - m[l, l])
        q = np.empty(4)
        q[0] = (m[l, j] - m[j, l]) / s
        q[1 + i], q[1 + j], q[1 + l] = s / 4, (m[j, i] + m[i, j]) / s, (m[l, i] + m[i, l]) / s
    q = np.asarray(q, np.float64)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotation(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a (4,) quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """(4,) unit quaternion a fraction ``t`` in [0, 1] of the shorter great-circle arc from q0 to q1."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 1 - 1e-9:  # (nearly) the same rotation: the arc is a line
        q = q0 + t * (q1 - q0)
    else:
        angle = np.arccos(dot)
        q = (np.sin((1 - t) * angle) * q0 + np.sin(t * angle) * q1) / np.sin(angle)
    return q / np.linalg.norm(q)


def catmull_rom(points: np.ndarray, knots: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(T, 3) points of the Catmull-Rom spline through (M, 3) ``points`` at strictly increasing (M,)
    ``knots``, evaluated at (T,) parameter values ``t`` in [knots[0], knots[-1]]."""
    p = np.asarray(points, np.float64)
    k = np.asarray(knots, np.float64)
    if len(p) == 1:
        return np.repeat(p, len(t), axis=0)
    # phantom ends, mirrored: the tangent at an end points at its neighbour
    p = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    k = np.concatenate([[2 * k[0] - k[1]], k, [2 * k[-1] - k[-2]]])
    out = np.empty((len(t), 3))
    for n, x in enumerate(np.asarray(t, np.float64)):
        i = int(np.clip(np.searchsorted(k, x, side="right") - 1, 1, len(k) - 3))  # segment k[i]..k[i+1]
        p0, p1, p2, p3 = p[i - 1:i + 3]
        t0, t1, t2, t3 = k[i - 1:i + 3]
        a1 = ((t1 - x) * p0 + (x - t0) * p1) / (t1 - t0)
        a2 = ((t2 - x) * p1 + (x - t1) * p2) / (t2 - t1)
        a3 = ((t3 - x) * p2 + (x - t2) * p3) / (t3 - t2)
        b1 = ((t2 - x) * a1 + (x - t0) * a2) / (t2 - t0)
        b2 = ((t3 - x) * a2 + (x - t1) * a3) / (t3 - t1)
        out[n] = ((t2 - x) * b1 + (x - t1) * b2) / (t2 - t1)
    return out


def interpolate_poses(poses, knots, n_frames: int) -> list[np.ndarray]:
    """``n_frames`` (4, 4) world_from_cam poses evenly spaced in the parameter from knots[0] to knots[-1]
    (both ends included; one frame: the first pose), through (M,) key ``poses`` at strictly increasing
    (M,) ``knots``: Catmull-Rom positions, slerped rotations."""
    poses = np.asarray(poses, np.float64)
    knots = np.asarray(knots, np.float64)
    t = np.linspace(knots[0], knots[-1], n_frames) if n_frames > 1 else knots[:1]
    centres = catmull_rom(poses[:, :3, 3], knots, t)
    quats = [quaternion(p[:3, :3]) for p in poses]
    out = []
    for x, centre in zip(t, centres):
        i = int(np.clip(np.searchsorted(knots, x, side="right") - 1, 0, max(len(knots) - 2, 0)))
        f = 0.0 if len(knots) == 1 else float(np.clip((x - knots[i]) / (knots[i + 1] - knots[i]), 0, 1))
        m = np.eye(4)
        m[:3, :3] = rotation(slerp(quats[i], quats[min(i + 1, len(quats) - 1)], f))
        m[:3, 3] = centre
        out.append(m)
    return out


def motion_knots(poses) -> np.ndarray:
    """(M,) strictly increasing knots for (M, 4, 4) poses: the distance moved plus the angle turned from
    each pose to the next, each as a fraction of its total (so a path that only turns, or only moves,
    still advances evenly), with a small floor so that repeated poses keep distinct knots."""
    poses = np.asarray(poses, np.float64)
    if len(poses) < 2:
        return np.zeros(len(poses))
    moved = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    rel = np.einsum("nji,njk->nik", poses[:-1, :3, :3], poses[1:, :3, :3])  # R_i^T R_{i+1}
    turned = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    parts = [s / s.sum() for s in (moved, turned) if s.sum() > 0]
    step = sum(parts) if parts else np.ones(len(moved))
    step = np.maximum(step, 1e-3 * np.max(step))
    return np.concatenate([[0.0], np.cumsum(step)])
