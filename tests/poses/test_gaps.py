"""A walk with a gap: the beer walk without frames 0031-0034 (one 43-degree turn between 0030 and 0035),
at 360x640. The sequential pass alone splits it (0000-0030 and 0035-0070: 36 of 67 placed, and the run
stops); bridging places every photo without a fold, and the loops the walk makes (it goes round 1.6 times)
are closed. A few minutes on 2 cores."""

import numpy as np
import pytest

from radiance.poses import PosesOptions, format_summary, run_poses
from radiance.poses import model as colmap_model

from builders import BEER, small_beer

pytestmark = [pytest.mark.skipif(not BEER.is_dir(), reason="beer photos not available"), pytest.mark.slow,
              pytest.mark.colmap]


def test_walk_with_a_gap_is_bridged(tmp_path):
    photos = tmp_path / "photos"
    names = small_beer(photos, [i for i in range(71) if not 31 <= i <= 34])
    r = run_poses(photos, tmp_path / "scene", PosesOptions())
    assert r.matcher == "sequential" and r.names == tuple(names)  # every photo placed, in one model
    stages = [s for s, _ in r.stage_seconds]
    assert "bridge" in stages and "remap" in stages and "exhaustive" not in stages
    assert "loops" in stages and "loop map" in stages  # the walk comes round again: its loops are closed
    c = r.loops
    assert c.closed and 0.5 * c.matched < c.kept <= c.matched
    # the 3 photos each side of the gap, matched under their poses (measured at this size: 6 of 9 kept)
    assert c.seam_matched == 9 and c.seam_kept >= 3
    (gap,) = r.gaps
    assert gap[:2] == ("0030.jpg", "0035.jpg") and gap[2] is not None and gap[3] >= 3
    model = colmap_model.load_sparse_model(tmp_path / "scene" / "sparse" / "0")
    jumps = colmap_model.consecutive_rotation_jumps(model.cameras)
    k = names.index("0030.jpg")
    assert 30 < jumps[k] < 60  # the gap turns as the walk did (43 degrees), not folded to the far side
    assert np.delete(jumps, k).max() < 35  # and no other consecutive pair turns more than a walk does
    assert r.folds() == []
    summary = format_summary(r)
    assert "0030.jpg -> 0035.jpg bridged" in summary and "warning" not in summary
    assert f"loops:          {c.kept} of {c.matched} pairs between the walk's passes and {c.seam_kept} of 9" in summary
