"""LLFF's spelling: `python scripts/imgs2poses.py SCENE [--match_type exhaustive_matcher|sequential_matcher]`
poses the photos already in SCENE/images (left as they are) and writes SCENE/poses_bounds.npy and the rest."""
import sys
from pathlib import Path

from radiance.cli import main

args = sys.argv[1:]
matcher = {"exhaustive_matcher": "exhaustive", "sequential_matcher": "sequential"}
if "--match_type" in args:
    i = args.index("--match_type")
    args[i:i + 2] = ["--matcher", matcher.get(args[i + 1], args[i + 1])]
scene = [a for a in args if not a.startswith("-") and a not in matcher.values()]
sys.exit(main(["poses", str(Path(scene[0]) / "images"), "--out", scene[0]] + [a for a in args if a != scene[0]])
         if scene else main(["poses", "--help"]))
