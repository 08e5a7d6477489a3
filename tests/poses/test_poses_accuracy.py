"""Poses of a small rendered `radiance synth` set against its ground-truth cameras (Umeyama-aligned)."""

import importlib.util
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

pytestmark = [pytest.mark.skipif(importlib.util.find_spec("radiance.synth") is None,
                                 reason="radiance.synth (issue 2) is not in this checkout yet"),
              pytest.mark.slow, pytest.mark.colmap]


def test_rendered_views_register_with_small_pose_errors(tmp_path):
    import poses_accuracy
    from radiance import synth

    scene = [name for name, _ in synth.list_scenes()][0]  # the textured diffuse object on textured ground
    # two orbit rings of 18 views at 320 px: ~10 s to render at 16 spp, ~15 s to pose on 2 cores
    m = poses_accuracy.check(scene, views=36, res=320, rig="orbit", work=tmp_path, spp=16)
    assert m["registered"] == m["views"] == 36
    assert m["median_rot_deg"] < 0.5
    assert m["median_centre_frac"] < 0.01
