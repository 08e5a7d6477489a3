"""``radiance compare``: fit several models on one dataset and summarise quality against epochs and time.

COMPARE/<model>/ are ordinary run folders (one fit each, radiance.stages.run_fit in a child process so
each model's peak memory is its own). COMPARE/summary.md and summary.json hold held-out PSNR / SSIM at the requested
epochs, training time to each (evaluations excluded), rays and samples per second and peak memory;
psnr_vs_time.png plots every evaluation; side_by_side.png shows one held-out view (truth, then each model).
With ``budget_minutes`` every model trains for at most that long: a model it stops is compared at equal
time, and the summary says which comparison was made and why.
"""

from __future__ import annotations

import PIL.Image  # noqa: F401  (before anything that may import pycolmap: after it, Pillow's PNG writes abort)
import json
import logging
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from radiance.config import RunConfig
from radiance.errors import InputError, Interrupted, StageError
from radiance.files import write_text
from radiance.settings import MODELS
from radiance.train.checkpoint_files import latest_epoch

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ModelRun:
    """One model's fit in a comparison. wall_s: the whole ``radiance fit`` (evaluations included);
    peak_memory_gib: that process's peak resident memory."""

    model: str
    run_dir: str
    wall_s: float
    peak_memory_gib: float
    stopped_by_budget: bool


def parse_models(text: str) -> list[str]:
    """'grid,nerf' -> ['grid', 'nerf']; InputError for unknown, repeated or missing names."""
    models = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in models if m not in MODELS]
    if not models or unknown or len(set(models)) != len(models):
        raise InputError(f"--models takes distinct names from {', '.join(MODELS)} separated by commas, got {text!r}")
    return models


def parse_epochs(text: str) -> list[int]:
    """'10,15,20' -> [10, 15, 20] (sorted, distinct, each >= 1); InputError otherwise."""
    try:
        epochs = sorted({int(e) for e in text.split(",") if e.strip()})
    except ValueError:
        epochs = []
    if not epochs or epochs[0] < 1:
        raise InputError(f"--epochs takes positive whole numbers separated by commas, got {text!r}")
    return epochs


def _fit_in_child(cfg_json: str, run_dir: str, progress: bool) -> tuple[str, float]:
    """Fit in this child process: ('done', its peak resident memory in GiB) or ('interrupted', signal)."""
    import resource

    from radiance import log as logs
    from radiance.stages import run_fit

    logs.configure()
    try:
        run_fit(RunConfig.from_json(cfg_json), Path(run_dir), resume=False, progress=progress, announce=log.info)
    except Interrupted as exc:  # its signal, not the exception: the parent raises its own
        return "interrupted", exc.signum
    return "done", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def fit_model(cfg: RunConfig, run_dir: Path, progress: bool) -> ModelRun:
    """Fit ``cfg`` into ``run_dir`` in a fresh child process (spawned: no Dr.Jit state is shared).

    Raises the child's InputError, Interrupted when a signal stopped it, StageError when it failed or died.
    """
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    budget = cfg.fit.budget_minutes
    log.info(f"[{cfg.model}] fitting {cfg.data} into {run_dir}: {cfg.fit.epochs} epochs"
             + (f" or {budget:g} minutes" if budget else ""))
    t0 = time.perf_counter()
    try:
        with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
            outcome, value = pool.submit(_fit_in_child, cfg.to_json(), str(run_dir), progress).result()
    except (InputError, KeyboardInterrupt):
        raise
    except BrokenProcessPool as exc:
        raise StageError(f"fitting {cfg.model} into {run_dir}: the fitting process died; see its messages "
                         "above") from exc
    except Exception as exc:
        raise StageError(f"fitting {cfg.model} into {run_dir} failed ({type(exc).__name__}: {exc})") from exc
    if outcome == "interrupted":
        raise Interrupted(int(value))
    from radiance.train.records import read_metrics

    records = read_metrics(run_dir)
    stopped = bool(budget) and bool(records) and (records[-1].epoch < cfg.fit.epochs
                                                  or records[-1].epoch_fraction < 1)
    return ModelRun(cfg.model, str(run_dir), time.perf_counter() - t0, value, stopped)


def model_summary(run: ModelRun, epochs: list[int]) -> dict:
    """JSON-ready figures of one run: metrics at the requested epochs (None when not reached) and the end."""
    from radiance.train.records import read_metrics

    records = read_metrics(Path(run.run_dir))
    whole = {r.epoch: r for r in records if r.epoch_fraction >= 1}
    last = records[-1]
    at = {str(e): ({"psnr": whole[e].psnr, "ssim": whole[e].ssim, "train_s": whole[e].elapsed_s}
                   if e in whole else None) for e in epochs}
    epochs_done = last.epoch - 1 + last.epoch_fraction
    return {**asdict(run), "epochs_trained": epochs_done, "at_epochs": at,
            "final": {"epoch": last.epoch, "psnr": last.psnr, "ssim": last.ssim, "train_s": last.elapsed_s},
            "rays_per_s": last.rays_per_s, "samples_per_s": last.samples_per_s,
            "curve": [[r.elapsed_s, r.psnr] for r in records]}


def comparison_kind(runs: dict[str, dict], budget: float | None) -> tuple[str, str]:
    """('equal epochs' | 'equal time', the reason in a sentence)."""
    stopped = [m for m, r in runs.items() if r["stopped_by_budget"]]
    if not budget:
        return "equal epochs", "no --budget was given, so every model trained for every requested epoch"
    if not stopped:
        return "equal epochs", f"every model finished its epochs inside the {budget:g}-minute budget"
    done = ", ".join(f"{m} after {runs[m]['epochs_trained']:.3g} epochs" for m in stopped)
    return "equal time", (f"the {budget:g}-minute budget stopped {done}; models are compared at equal training "
                          "time, and epochs not reached are left blank")


def summary_markdown(summary: dict) -> str:
    """The summary as a Markdown report."""
    lines = [f"# Comparison on {summary['data']}", "",
             f"**{summary['comparison']}**: {summary['reason']}.", "",
             "Training time excludes held-out evaluations; PSNR/SSIM are the mean over the held-out views.", "",
             "| model | epoch | PSNR (dB) | SSIM | training time (s) |", "|---|---|---|---|---|"]
    for model, r in summary["runs"].items():
        for epoch, m in r["at_epochs"].items():
            lines.append(f"| {model} | {epoch} | " + (f"{m['psnr']:.2f} | {m['ssim']:.4f} | {m['train_s']:.1f} |"
                                                     if m else "not reached | | |"))
        f = r["final"]
        lines.append(f"| {model} | end ({r['epochs_trained']:.3g} epochs) | {f['psnr']:.2f} | {f['ssim']:.4f} | "
                     f"{f['train_s']:.1f} |")
    lines += ["", "| model | rays/s | samples/s | peak memory (GiB) | fit wall time (s) | stopped by budget |",
              "|---|---|---|---|---|---|"]
    for model, r in summary["runs"].items():
        lines.append(f"| {model} | {r['rays_per_s']:.0f} | {r['samples_per_s']:.3g} | {r['peak_memory_gib']:.2f} | "
                     f"{r['wall_s']:.1f} | {'yes' if r['stopped_by_budget'] else 'no'} |")
    lines += ["", f"![PSNR against training time]({summary['plot']})", "",
              f"![held-out view {summary['view']}: truth | {' | '.join(summary['runs'])}]({summary['side_by_side']})",
              ""]
    return "\n".join(lines)


def plot_curves(path: Path, runs: dict[str, dict]) -> None:
    """PSNR (dB) against training time (s), one line per model, log time axis."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for model, r in runs.items():
        t, p = zip(*r["curve"])
        ax.plot(np.maximum(t, 1e-2), p, marker="o", markersize=3, label=model)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # decade labels only: no overlaps
    ax.set_xlabel("training time (s, log scale)")
    ax.set_ylabel("held-out PSNR (dB)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def side_by_side(path: Path, runs: dict[str, dict]) -> str:
    """Truth and each model's render of the first held-out view, left to right, as one PNG; its name."""
    from radiance.images import to_uint8, write_png
    from radiance.render.image import render_image
    from radiance.train.run import load_run, restore_run

    first = next(iter(runs.values()))
    cfg, dataset = load_run(Path(first["run_dir"]))
    if len(dataset.test) == 0:
        raise InputError(f"{cfg.data}: no held-out views to compare")
    view = dataset.test[0]
    panels = [dataset.images[view]]
    for r in runs.values():
        run_dir = Path(r["run_dir"])
        cfg, ds = load_run(run_dir)
        field, _, background = restore_run(run_dir, cfg, ds, latest_epoch(run_dir))
        panels.append(render_image(field, ds.cameras[view], background, cfg.render.chunk_rays)[0])
    gap = np.ones((panels[0].shape[0], 4, 3), dtype=np.float32)
    row = np.concatenate([p for panel in panels for p in (panel, gap)][:-1], axis=1)
    write_png(path, to_uint8(row))
    return dataset.names[view]


def compare(data, configs: dict[str, RunConfig], out, epochs: list[int], progress: bool = True) -> Path:
    """Fit each model's config on ``data`` into out/<model>/ and write the summary, plot and side-by-side
    image; returns out.

    configs: model name -> its RunConfig (data and epochs are set here); epochs: epochs to report (each
    model trains max(epochs), or until its fit.budget_minutes of training).
    """
    out, data = Path(out), Path(data).resolve()
    from radiance.data import describe

    describe(data)  # a missing or unreadable dataset fails here, before anything is written

    for model in configs:
        if latest_epoch(out / model):
            raise InputError(f"{out / model} already holds a fit; choose another --out or delete it")
    configs = {m: replace(cfg, data=str(data), fit=replace(cfg.fit, epochs=max(epochs))) for m, cfg in configs.items()}
    budget = max(cfg.fit.budget_minutes for cfg in configs.values()) or None
    out.mkdir(parents=True, exist_ok=True)
    runs = {m: model_summary(fit_model(cfg, out / m, progress), epochs) for m, cfg in configs.items()}
    kind, reason = comparison_kind(runs, budget)
    summary = {"data": str(data), "models": list(configs), "epochs": epochs, "budget_minutes": budget,
               "comparison": kind, "reason": reason, "plot": "psnr_vs_time.png", "side_by_side": "side_by_side.png",
               "runs": runs}
    plot_curves(out / summary["plot"], runs)
    from radiance import backend

    backend.use_variant(next(iter(configs.values())).device)
    summary["view"] = side_by_side(out / summary["side_by_side"], runs)
    write_text(out / "summary.json", json.dumps(summary, indent=2))
    write_text(out / "summary.md", summary_markdown(summary))
    return out
