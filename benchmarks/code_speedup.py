"""An earlier commit's fit against today's on one dataset, one after the other: issue 16's item 5.

Extracts the earlier commit's tree (`git archive`, default bbc1509: the code issue 6 measured beer with)
into OUT/old_code and runs its `radiance fit` there (its own code: PYTHONPATH and the working directory
are that tree), then today's, with the same command: issue 6's, `fit DATA --downscale 8 --epochs 10
--batch-rays 8192`. Prints the cores' sgemm before and after each fit, the held-out PSNR and training time
of every epoch for both, the ratio of their training times (equal rays, so the ratio of rays per second),
and when today's code reaches the earlier one's final PSNR. A fit whose run folder already holds every
epoch is kept, not run again; nothing else under OUT is overwritten.

    .venv/bin/python benchmarks/code_speedup.py out/beer_run2 [--old bbc1509] [--epochs 10] [--out out/bench/speedup]

Needs the commit in this clone's history (a shallow clone: `git fetch --unshallow`). About 45 minutes for
beer's 10 epochs on 2 cores.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from peers import run

from radiance.cores import sgemm_gflops

ROOT = Path(__file__).resolve().parents[1]


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", help="dataset folder both fits read (beer: `radiance poses ../shared/data/beer/images --out DIR`)")
    p.add_argument("--old", default="bbc1509", help="the earlier commit (default bbc1509, issue 6's)")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--downscale", type=int, default=8)
    p.add_argument("--batch-rays", type=int, default=8192)
    p.add_argument("--out", default="out/bench/speedup")
    return p.parse_args()


def extract(rev: str, dest: Path) -> None:
    """The tree of commit ``rev`` written into the new folder ``dest`` (kept when an earlier run wrote it),
    through a temporary folder beside it, so that an interrupted extraction never looks complete."""
    if (dest / "radiance" / "cli.py").is_file():
        return
    if dest.exists():
        sys.exit(f"code_speedup: {dest} is not a tree this benchmark extracted; remove it or pick another --out")
    got = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True)
    if got.returncode:
        sys.exit(f"code_speedup: git archive {rev} failed ({got.stderr.decode().strip()}); "
                 "a shallow clone needs `git fetch --unshallow`")
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest.parent) as tmp:
        tree = Path(tmp) / "tree"
        with tarfile.open(fileobj=io.BytesIO(got.stdout)) as tar:
            tar.extractall(tree, filter="data")
        tree.rename(dest)


def epochs(run_dir: Path) -> list[tuple[float, float]]:
    """(training s, held-out dB) at the end of each epoch of a run (records inside an epoch left out)."""
    path = run_dir / "metrics.json"
    if not path.is_file():
        return []
    records = json.loads(path.read_text())
    records = records["records"] if isinstance(records, dict) else records
    return [(r["elapsed_s"], r["psnr"]) for r in records if r.get("epoch_fraction", 1.0) >= 1.0]


def fit(code: Path, data: Path, run_dir: Path, args: argparse.Namespace, label: str) -> list[tuple[float, float]]:
    """The per-epoch curve of ``code``'s fit of ``data`` into ``run_dir`` (run unless it is complete there)."""
    curve = epochs(run_dir)
    if len(curve) >= args.epochs:
        print(f"== {label}: kept {run_dir}")
        return curve
    if run_dir.exists():
        sys.exit(f"code_speedup: {run_dir} holds an unfinished run; remove it or pick another --out")
    cmd = [sys.executable, "-m", "radiance.cli", "fit", str(data), "--out", str(run_dir), "--downscale",
           str(args.downscale), "--epochs", str(args.epochs), "--batch-rays", str(args.batch_rays), "--no-progress"]
    print(f"sgemm {sgemm_gflops.__wrapped__():.1f} GFLOP/s before")
    # `python -m` imports the working directory's code first: each fit runs in its own tree
    run(cmd, label, cwd=code, env={**os.environ, "PYTHONPATH": str(code)})
    print(f"sgemm {sgemm_gflops.__wrapped__():.1f} GFLOP/s after")
    return epochs(run_dir)


def main() -> int:
    args = parse()
    data, out = Path(args.data).resolve(), Path(args.out).resolve()
    if not data.is_dir():
        sys.exit(f"code_speedup: no dataset folder {data}; make beer's with `radiance poses ../shared/data/beer/images --out DIR`")
    extract(args.old, out / "old_code")
    old = fit(out / "old_code", data, out / "old", args, f"{args.old}'s fit")
    new = fit(ROOT, data, out / "new", args, "today's fit")
    print(f"\nheld-out dB / training s at each epoch's end ({args.old}, then today's)")
    for k, ((t_old, p_old), (t_new, p_new)) in enumerate(zip(old, new), 1):
        print(f"  epoch {k:2d}  {p_old:5.2f} dB {t_old:7.1f} s   {p_new:5.2f} dB {t_new:7.1f} s")
    (t_old, p_old), (t_new, p_new) = old[-1], new[-1]
    print(f"training time {t_old:.1f} s against {t_new:.1f} s: today's code {t_old / t_new:.2f}x the rays per second "
          f"over the fit ({p_new - p_old:+.2f} dB at the end)")
    if len(old) > 1 and len(new) > 1:
        last_old, last_new = old[-1][0] - old[-2][0], new[-1][0] - new[-2][0]
        print(f"the last epoch alone (the steady state): {last_old:.1f} s against {last_new:.1f} s, "
              f"{last_old / last_new:.2f}x")
    reached = [k for k, (_, p) in enumerate(new, 1) if p >= p_old]
    print(f"today's code reaches {args.old}'s final {p_old:.2f} dB " +
          (f"by epoch {reached[0]} ({new[reached[0] - 1][0]:.1f} s, {t_old / new[reached[0] - 1][0]:.1f}x sooner)"
           if reached else "at no epoch's end"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
