"""``radiance report RUN_OR_COMPARE``: a self-contained HTML page of a run, and the same as Markdown.

Every number comes from the files the stages wrote (means are of values listed there; the scene frame is
the one ``radiance.frame`` derives from the dataset's files, as the fit did); none comes from a model:

- RUN/config.json and RUN/metrics.json (``radiance fit``); RUN/render/test/index.json, its PNGs and
  RUN/render/orbit.gif (``radiance render``);
- the dataset folder that config.json names (``data``): its images and cameras (``radiance.dataset``),
  manifest.json's bbox (``radiance synth``), poses_bounds.npy (near/far), and when ``radiance poses`` made
  it: sparse/0/*.bin (cameras, 3D points), colmap/stages.json (registration, models, photos left out,
  reprojection error), colmap/features.args.json (every readable photo) and colmap/input/ (those photos);
- COMPARE/summary.json (the models' table), COMPARE/*.png (its figures: PSNR against time, views side by
  side) and the run folders COMPARE/<model>/ (``radiance compare``).

Writes OUT.html, OUT.md and OUT_files/ (every image, linked by relative path) beside them, built in a
temporary folder and renamed into place. A piece whose files are missing is left out, heading and all.
The blocks and their HTML / Markdown live in ``report_page``, the pictures in ``report_figures``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.report import figures
from radiance.errors import InputError
from radiance.report.page import Contents, Image, Para, Row, Section, Table, to_html, to_markdown


class Assets:
    """The report's image folder: ``folder`` on disk, linked from the page as ``prefix/<name>``."""

    def __init__(self, folder: Path, prefix: str):
        self.folder, self.prefix = folder, prefix
        self.copied: dict[Path, str] = {}  # source file -> its name here: each file is copied once
        folder.mkdir(parents=True, exist_ok=True)

    def png(self, name: str, pixels: np.ndarray, alt: str, width: int | None = None) -> Image:
        """Save (H, W, 3) uint8 pixels as ``name``."""
        from PIL import Image as PILImage

        PILImage.fromarray(pixels).save(self.folder / name)
        return Image(f"{self.prefix}/{name}", alt, width)

    def copy(self, name: str, src: Path, alt: str, width: int | None = None) -> Image:
        """Copy file ``src`` in as ``name`` (or reuse its earlier copy)."""
        key = Path(src).resolve()
        if key not in self.copied:
            shutil.copyfile(src, self.folder / name)
            self.copied[key] = name
        return Image(f"{self.prefix}/{self.copied[key]}", alt, width)

    def figure(self, name: str, fig, alt: str, width: int | None = None) -> Image:
        """Save a matplotlib Figure as PNG."""
        figures.save(fig, self.folder / name)
        return Image(f"{self.prefix}/{name}", alt, width)


# ---------------------------------------------------------------- reading the stages' files

@dataclass(frozen=True)
class RunFiles:
    """One fitted run as its files hold it. config: config.json; metrics: metrics.json's records (by
    epoch); views: render/test/index.json or None; label: the model's name in a comparison."""

    folder: Path
    label: str
    config: dict
    metrics: list[dict]
    views: dict | None


def _read_json(path: Path, what: str):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not readable JSON ({type(exc).__name__}); {what}") from None


def read_run(folder: Path, label: str = "") -> RunFiles:
    """A run folder's files; InputError when config.json or metrics.json is missing, bad or empty."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder} does not exist; give a run folder (radiance fit --out RUN) or a "
                         f"comparison folder (radiance compare --out COMPARE)")
    if not (folder / "config.json").is_file():
        raise InputError(f"{folder} holds no config.json: it is neither a run folder (radiance fit) nor a "
                         f"comparison folder (summary.json from radiance compare)")
    config = _read_json(folder / "config.json", "re-run `radiance fit`")
    if not isinstance(config, dict):
        raise InputError(f"{folder / 'config.json'} is not a run config (a JSON object); re-run `radiance fit`")
    path = folder / "metrics.json"
    records = _read_json(path, "re-run `radiance fit`") if path.is_file() else []
    if not isinstance(records, list) or not records or not all(isinstance(r, dict) and "epoch" in r
                                                               for r in records):
        raise InputError(f"{folder} has no metrics ({path.name} missing or empty): the fit has not finished "
                         f"an epoch; run `radiance fit` (or `radiance fit --resume {folder}`) first")
    index = folder / "render" / "test" / "index.json"
    views = _read_json(index, "re-run `radiance render`") if index.is_file() else None
    return RunFiles(folder, label or config.get("model", "grid"), config, sorted(records, key=lambda r: r["epoch"]),
                    views)


def load_data(run: RunFiles):
    """The run's dataset as the fit saw it (radiance.dataset.Dataset), or None when it cannot be read."""
    from radiance.data.dataset import load_dataset

    frame = run.config.get("frame") or {}
    try:
        return load_dataset(run.config["data"], downscale=run.config.get("downscale", 1),
                            holdout_every=run.config.get("holdout_every"), center=frame.get("center"),
                            radius=frame.get("radius"), up=frame.get("up"), masks=run.config.get("masks"))
    except (InputError, KeyError, TypeError, AttributeError):
        return None


@dataclass(frozen=True)
class PosesFiles:
    """What ``radiance poses`` left in SCENE. photos: every readable photo (names); photo_dir: where they
    are; registered: the model's photos; dropped/other_models: from colmap/stages.json; reproj_px: mean
    reprojection error (px) or None; points: (P, 3) float64 world points; cameras: registered Camera list."""

    photos: tuple[str, ...]
    photo_dir: Path
    registered: tuple[str, ...]
    dropped: tuple[str, ...]
    other_models: tuple[tuple[str, ...], ...]
    matcher: str | None
    reproj_px: float | None
    points: np.ndarray
    cameras: list


def read_poses(scene: Path) -> PosesFiles | None:
    """SCENE's COLMAP files (see the module docstring), or None when it has no readable sparse/0.

    Registration details need colmap/stages.json and features.args.json (``radiance poses`` writes both);
    without them only the model's own photos and points are known.
    """
    from radiance.poses.model import load_sparse_model

    scene = Path(scene)
    try:
        model = load_sparse_model(scene / "sparse" / "0")
    except InputError:
        return None
    stages, args = scene / "colmap" / "stages.json", scene / "colmap" / "features.args.json"
    done = _read_json(stages, "re-run `radiance poses`") if stages.is_file() else {}
    args = _read_json(args, "re-run `radiance poses`") if args.is_file() else {}
    done, args = (d if isinstance(d, dict) else {} for d in (done, args))
    try:
        photos = tuple(args.get("names", ()))
        mapped = done.get("map", {}).get("result", {})
        models = mapped.get("models", [])
        others = tuple(tuple(m["names"]) for m in models[1:])
        dropped, reproj = tuple(mapped.get("dropped", ())), float(models[0]["reproj"]) if models else None
        matcher = done.get("match", {}).get("result", {}).get("matcher")
    except (AttributeError, KeyError, TypeError, ValueError, IndexError):  # another layout: model facts only
        photos, others, dropped, reproj, matcher = (), (), (), None, None
    # The photos as COLMAP read them: its working copies, or the folder it read in place (imgs2poses.py).
    dirs = [scene / "colmap" / "input"] + ([Path(args["image_dir"])] if isinstance(args.get("image_dir"), str) else [])
    photo_dir = next((d for d in dirs if photos and all((d / n).is_file() for n in photos)), None)
    if photo_dir is None:
        photos, photo_dir = tuple(model.names), scene / "images"
    return PosesFiles(photos, photo_dir, tuple(model.names), dropped, others, matcher, reproj, model.points,
                      list(model.cameras))


# ---------------------------------------------------------------- formatting helpers

GIF_CAPTION = "the fitted scene along the render camera path (render/orbit.gif)"


def _num(value, digits: int) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def milestone_epochs(epochs: list[int]) -> list[int]:
    """Epochs the table lists: every epoch of a run of at most 10, else every 5th and the last."""
    if len(epochs) <= 10:
        return list(epochs)
    return [e for e in epochs if e % 5 == 0 or e == epochs[-1]]


def progress(record: dict) -> float:
    """Epochs trained when a metrics.json record was taken: epoch - 1 + epoch_fraction."""
    return record["epoch"] - 1 + float(record.get("epoch_fraction", 1.0))


def epoch_seconds(records: list[dict]) -> list[float]:
    """Training seconds of each epoch: differences of metrics.json's cumulative elapsed_s."""
    elapsed = [float(r.get("elapsed_s", np.nan)) for r in records]
    return [b - a for a, b in zip([0.0] + elapsed[:-1], elapsed)]


def flatten(config: dict, prefix: str = "") -> dict[str, str]:
    """{'fit.lr_grid': '0.1', ...} of a (two-level) config dict."""
    out = {}
    for key, value in config.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = json.dumps(value) if isinstance(value, (list, tuple, type(None))) else str(value)
    return out


def _fit_width(path: Path, max_w: int = 320, max_h: int = 360) -> int:
    """Display width (px) that fits an image file into max_w x max_h, keeping its aspect ratio."""
    from PIL import Image as PILImage

    with PILImage.open(path) as im:
        w, h = im.size
    return max(1, round(min(max_w, max_h * w / h)))


def _display_width(path: Path) -> int:
    """Display width (px) of a figure: plots as they are, small renders enlarged up to 4x (to 640 x 360)."""
    from PIL import Image as PILImage

    with PILImage.open(path) as im:
        w, h = im.size
    return w if w >= 400 else round(w * max(1.0, min(4.0, 640 / w, 360 / h)))


def _uint8(rgb: np.ndarray) -> np.ndarray:
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


# ---------------------------------------------------------------- sections

def capture_section(run: RunFiles, data, poses: PosesFiles | None, assets: Assets) -> Section | None:
    """Photo count, registration, a contact sheet and camera positions (with the sparse points)."""
    blocks = []
    if poses is not None:
        failed = [n for n in poses.photos if n not in set(poses.registered)]
        text = (f"{len(poses.photos)} photos read; {len(poses.registered)} registered by COLMAP"
                + (f" ({poses.matcher} matching)" if poses.matcher else "") + ".")
        blocks.append(Para(text))
        why = {n: "placed unreliably (few, badly fitting points)" for n in poses.dropped}
        why.update({n: f"in separate model {k + 1}" for k, names in enumerate(poses.other_models) for n in names})
        if failed:
            blocks.append(Table(("photo not registered", "why"),
                                tuple((n, why.get(n, "not placed")) for n in failed)))
        sheet = figures.contact_sheet([poses.photo_dir / n for n in poses.photos], set(failed))
        blocks.append(assets.png("contact_sheet.png", sheet, "contact sheet of the photos"
                                 + (" (red: not registered)" if failed else "")))
    elif data is not None:
        blocks.append(Para(f"{len(data.names)} images ({data.format} dataset, no structure-from-motion stage): "
                           f"{len(data.train)} for training, {len(data.test)} held out."))
        sheet = figures.contact_sheet_arrays([_uint8(im) for im in data.images], list(data.names))
        blocks.append(assets.png("contact_sheet.png", sheet, "contact sheet of the dataset's images"))
    else:
        return None
    if data is not None:
        test = np.zeros(len(data.cameras), bool)
        test[data.test] = True
        cameras, labels = list(data.cameras), test
    else:
        cameras, labels = poses.cameras, np.zeros(len(poses.cameras), bool)
    points = poses.points if poses is not None else None
    frame = getattr(data, "frame", None)
    fig = figures.camera_plot(cameras, labels, points, None if frame is None else frame.up)
    blocks.append(assets.figure("cameras.png", fig, "camera positions, top-down and side views"))
    blocks.append(Para("Camera centres (train blue, held out orange) with their viewing directions"
                       + (" and COLMAP's sparse points (grey)" if points is not None and len(points) else "")
                       + "; up is the scene frame's up vector" + ("" if frame is not None else
                                                                 " (here the cameras' mean up vector)") + "."))
    return Section("Capture", tuple(blocks))


def poses_section(run: RunFiles, data, poses: PosesFiles | None) -> Section | None:
    """Reprojection error, near/far bounds and the scene frame, from the files that hold them."""
    rows = []
    if poses is not None:
        if poses.reproj_px is not None:
            rows.append(("mean reprojection error", f"{poses.reproj_px:.2f} px (colmap/stages.json)"))
        rows.append(("3D points", f"{len(poses.points)} (sparse/0/points3D.bin)"))
    elif data is not None:
        rows.append(("poses", f"given by the {data.format} dataset (no structure-from-motion)"))
    root = Path(run.config.get("data", ""))
    bounds_file = root / "poses_bounds.npy"
    if bounds_file.is_file():
        try:
            b = np.load(bounds_file, allow_pickle=False)[:, 15:17]
            rows.append(("near / far", f"near {b[:, 0].min():.3g} .. far {b[:, 1].max():.3g} world units (median "
                                       f"{np.median(b[:, 0]):.3g} / {np.median(b[:, 1]):.3g}; poses_bounds.npy)"))
        except (OSError, ValueError, IndexError):
            pass
    elif data is not None and data.bounds is not None:
        rows.append(("near / far", f"near {data.bounds[:, 0].min():.3g} .. far {data.bounds[:, 1].max():.3g} "
                                   "world units"))
    if data is not None and getattr(data, "frame", None) is not None:
        from radiance.frame import describe

        overrides = [k for k, v in (run.config.get("frame") or {}).items() if v is not None]
        found = "the cameras" + (" and sparse points" if poses is not None else "")
        rows.append(("scene frame", describe(data.frame) + (f" (found from {found}; " + ", ".join(overrides)
                                                              + " set in config.json)" if overrides else
                                                              f" (found from {found} by radiance.frame)")))
    if data is not None and data.bbox is not None:
        synth = (root / "manifest.json").is_file()
        rows.append(("modelled box", " .. ".join("(" + ", ".join(f"{v:.3g}" for v in c) + ")" for c in data.bbox)
                     + (" (manifest.json)" if synth else " (the scene frame's)")))
    if not rows:
        return None
    return Section("Poses", (Table(("", ""), tuple(rows)),))


def table_records(records: list[dict]) -> list[tuple[str, dict, float]]:
    """(epoch label, record, training seconds since the previous row) for the epoch table: whole epochs at
    milestone_epochs, and a last record taken inside an epoch (a budget stop) as e.g. '2.4'."""
    whole = [r for r in records if r.get("epoch_fraction", 1.0) >= 1]
    seconds = dict(zip([r["epoch"] for r in whole], epoch_seconds(whole)))
    by_epoch = {r["epoch"]: r for r in whole}
    rows = [(str(e), by_epoch[e], seconds[e]) for e in milestone_epochs(list(by_epoch))]
    last = records[-1]
    if last.get("epoch_fraction", 1.0) < 1:
        before = whole[-1].get("elapsed_s", 0.0) if whole else 0.0
        rows.append((f"{progress(last):.3g}", last, last.get("elapsed_s", np.nan) - before))
    return rows


def training_section(runs: list[RunFiles], assets: Assets) -> Section:
    """PSNR and loss against epoch, the held-out table at milestone epochs, time per epoch, all settings."""
    blocks = [assets.figure("training.png", figures.training_plot(
        [(r.label, r.metrics) for r in runs]), "held-out PSNR and training loss against epoch")]
    for r in runs:
        rows = tuple((label, _num(rec.get("psnr"), 2), _num(rec.get("ssim"), 4), _num(rec.get("loss"), 5),
                      _num(rec.get("elapsed_s"), 1), _num(s, 1)) for label, rec, s in table_records(r.metrics))
        if len(runs) > 1:
            blocks.append(Para(f"{r.label} ({r.folder.name}/)"))
        blocks.append(Table(("epoch", "held-out PSNR (dB)", "SSIM", "training loss", "training time (s)",
                             "since the row before (s)"), rows))
        done = progress(r.metrics[-1])
        total = float(r.metrics[-1].get("elapsed_s", np.nan))
        rate = f", {total / done:.1f} s of training per epoch on average" if done >= 1 else ""
        blocks.append(Para(f"{done:.3g} epoch{'' if done == 1 else 's'}{rate} ({total:.1f} s of training in all, "
                           "evaluation excluded)."))
    settings = [flatten(r.config) for r in runs]
    keys = list(dict.fromkeys(k for s in settings for k in s))
    blocks.append(Table(("setting", *[r.label for r in runs]), tuple((k, *[s.get(k, "") for s in settings])
                                                                    for k in keys)))
    return Section("Training", tuple(blocks))


def results_section(run: RunFiles, data, assets: Assets, title: str = "Results") -> Section | None:
    """Each held-out view: truth, prediction, error and depth side by side; the orbit GIF."""
    test = run.folder / "render" / "test"
    blocks = []
    views = [v for v in (run.views or {}).get("views", [])
             if all((test / v.get(k, "")).is_file() for k in ("image", "error", "depth_png"))]
    if views:
        names = list(data.names) if data is not None else []
        tag = run.label
        rows = []
        for i, v in enumerate(views):
            cells = [v["source"], f"{v['psnr']:.2f}", f"{v['ssim']:.4f}"]
            if data is not None and v["source"] in names:
                cells.append(assets.png(f"{tag}_view{i}_truth.png", _uint8(data.images[names.index(v["source"])]),
                                        f"truth {v['source']}", 160))
            elif data is not None:
                cells.append("")
            cells += [assets.copy(f"{tag}_view{i}_{k}.png", test / v[k], f"{k} {v['source']}", 160)
                      for k in ("image", "error", "depth_png")]
            rows.append(tuple(cells))
        header = ("view", "PSNR (dB)", "SSIM") + (("truth",) if data is not None else ()) + \
                 ("prediction", "error (0..0.25)", "depth")
        blocks.append(Para(f"Held-out views rendered from the epoch {run.views.get('epoch', '?')} checkpoint; "
                           f"mean PSNR {np.mean([v['psnr'] for v in views]):.2f} dB, "
                           f"SSIM {np.mean([v['ssim'] for v in views]):.4f} (render/test/index.json)."))
        blocks.append(Table(header, tuple(rows)))
    gif = run.folder / "render" / "orbit.gif"
    if gif.is_file():
        blocks.append(assets.copy(f"{run.label}_orbit.gif", gif, GIF_CAPTION, _fit_width(gif)))
    return Section(title, tuple(blocks)) if blocks else None


def comparison_section(compare: Path, assets: Assets) -> Section | None:
    """The models' tables, notes and figures of summary.md (``radiance compare``'s own report), or, without
    it, summary.json's scalar fields per model; PNGs in COMPARE that summary.md does not show go last."""
    blocks = []
    if (compare / "summary.md").is_file():
        for block in markdown_blocks((compare / "summary.md").read_text()):
            if isinstance(block, Image):  # a figure of compare's: copy it beside the page
                src = compare / block.path
                if src.is_file() and src.resolve().parent == compare.resolve():
                    blocks.append(assets.copy(f"compare_{src.name}", src, block.alt, _display_width(src)))
            else:
                blocks.append(block)
    rows = model_rows(_read_json(compare / "summary.json", "re-run `radiance compare`"))
    if rows and not any(isinstance(b, Table) for b in blocks):
        keys = [k for k in dict.fromkeys(k for r in rows for k in r)
                if all(not isinstance(r.get(k), (dict, list)) for r in rows)]
        blocks.append(Table(tuple(keys), tuple(tuple(_cell(r.get(k)) for k in keys) for r in rows)))
    for png in sorted(compare.glob("*.png")):
        if png.resolve() not in assets.copied:
            blocks.append(assets.copy(f"compare_{png.name}", png, png.stem.replace("_", " "), _display_width(png)))
    return Section("Comparison", tuple(blocks)) if blocks else None


MD_IMAGE = re.compile(r"^!\[([^\]]*)\]\(([^)\s]+)\)$")


def markdown_blocks(text: str) -> list:
    """Para, Table and Image blocks of a Markdown text: pipe tables, lines that are just an image, other
    lines as paragraphs (headings' #s and bold **s dropped)."""
    blocks, table = [], []

    def cells(line):
        return tuple(c.strip().replace("\\|", "|") for c in line.strip().strip("|").split("|"))

    for line in text.splitlines() + [""]:
        if line.lstrip().startswith("|"):
            table.append(line)
            continue
        if table:
            rows = [cells(r) for r in table if not set(r.replace("|", "").strip()) <= set("-: ")]
            blocks.append(Table(rows[0], tuple(rows[1:])))
            table = []
        text_line = line.strip().lstrip("#").strip().replace("**", "")
        if MD_IMAGE.match(text_line):
            alt, path = MD_IMAGE.match(text_line).groups()
            blocks.append(Image(path, alt))
        elif text_line:
            blocks.append(Para(text_line))
    return blocks


def model_rows(summary) -> list[dict]:
    """One dict per model from summary.json: {"runs": {model: {...}}}, a list of records, {"models": [...]}
    or {model: {...}}."""
    models = summary.get("runs", summary.get("models", summary)) if isinstance(summary, dict) else summary
    if isinstance(models, dict) and models and all(isinstance(v, dict) for v in models.values()):
        models = [{"model": k, **v} for k, v in models.items()]
    return models if isinstance(models, list) and all(isinstance(r, dict) for r in models) else []


def _cell(value) -> str:
    if isinstance(value, float):
        return _num(value, 4 if abs(value) < 1 else 2)
    return "" if value is None else str(value)


def summary_section(runs: list[RunFiles], poses: PosesFiles | None, data, sections: list[Section],
                    assets: Assets) -> Section:
    """The page's opening: the orbit GIF beside the final numbers, then the contents."""
    rows = []
    for r in runs:
        last, tag = r.metrics[-1], f" ({r.label})" if len(runs) > 1 else ""
        epochs = progress(last)
        rows += [(f"held-out PSNR{tag}",
                  f"{_num(last.get('psnr'), 2)} dB after {epochs:.3g} epoch{'' if epochs == 1 else 's'}"),
                 (f"held-out SSIM{tag}", _num(last.get("ssim"), 4)),
                 (f"training time{tag}", f"{_num(last.get('elapsed_s'), 1)} s")]
        views = (r.views or {}).get("views", [])
        if views:
            rows.append((f"rendered views{tag}", f"{len(views)} held out, mean PSNR "
                                                 f"{np.mean([v['psnr'] for v in views]):.2f} dB"))
    if poses is not None:
        rows.append(("photos", f"{len(poses.photos)} read, {len(poses.registered)} registered"))
    elif data is not None:
        rows.append(("images", f"{len(data.names)} ({data.format} dataset)"))
    table = Table(("", ""), tuple(rows))
    gif = runs[0].folder / "render" / "orbit.gif"
    top = Row((assets.copy("orbit.gif", gif, GIF_CAPTION, _fit_width(gif)), table)) if gif.is_file() \
        else table
    return Section("Summary", (top, Contents(tuple(s.title for s in sections))))


# ---------------------------------------------------------------- the command

def _sources(src: Path) -> tuple[list[RunFiles], Path | None]:
    """(run folders, comparison folder or None) of a RUN or COMPARE folder; InputError otherwise."""
    if (src / "summary.json").is_file():
        summary = _read_json(src / "summary.json", "re-run `radiance compare`")
        listed = summary.get("models") if isinstance(summary, dict) else None
        names = [m for m in listed if isinstance(m, str)] if isinstance(listed, list) else []
        folders = [src / m for m in names] or sorted(src.iterdir())  # compare's order of models, when it says
        runs = [read_run(d, d.name) for d in folders
                if d.is_dir() and (d / "config.json").is_file() and (d / "metrics.json").is_file()]
        if not runs:
            raise InputError(f"{src} has summary.json but no finished run folders (COMPARE/<model>/ with "
                             f"config.json and metrics.json); re-run `radiance compare`")
        return runs, src
    return [read_run(src)], None


def _check_out(out: Path) -> None:
    """InputError unless ``out``'s folder exists (or can be made) and is writable."""
    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"--out {out} must name an .html file (the Markdown goes beside it as .md)")
    probe = out.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {out} ({probe} is not a writable folder); choose another --out")


def write_report(src, out=None) -> tuple[Path, Path]:
    """Write the report of a run or comparison folder ``src``; returns (HTML path, Markdown path).

    out: the .html file (default SRC/report.html); OUT.md and OUT_files/ go beside it.
    """
    src = Path(src)
    out = Path(out) if out is not None else src / "report.html"
    _check_out(out)
    runs, compare = _sources(src)  # bad input fails before anything is written
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.stem}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        files = f"{out.stem}_files"
        assets = Assets(tmp / files, files)
        title, meta, sections = build(runs, compare, assets)
        (tmp / out.name).write_text(to_html(title, meta, sections))
        (tmp / f"{out.stem}.md").write_text(to_markdown(title, meta, sections))
        _swap_in(tmp, out.parent, [files, f"{out.stem}.md", out.name])  # the page last: it links the rest
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out, out.with_suffix(".md")


def build(runs: list[RunFiles], compare: Path | None, assets: Assets) -> tuple[str, str, list[Section]]:
    """(title, source line, sections) of the report."""
    data = load_data(runs[0])
    poses = read_poses(Path(runs[0].config.get("data", ""))) if runs[0].config.get("data") else None
    sections = [capture_section(runs[0], data, poses, assets), poses_section(runs[0], data, poses),
                training_section(runs, assets)]
    for r in runs:
        sections.append(results_section(r, data, assets, "Results" if len(runs) == 1 else f"Results: {r.label}"))
    if compare is not None:
        sections.append(comparison_section(compare, assets))
    sections = [s for s in sections if s is not None]
    data_name = Path(runs[0].config.get("data", "")).name
    name = (compare or runs[0].folder).resolve().name + (f" of {data_name}" if data_name else "")
    meta = f"{'comparison' if compare else 'run'} {(compare or runs[0].folder).resolve()}; data " \
           f"{runs[0].config.get('data', 'unknown')}"
    return f"radiance report: {name}", meta, [summary_section(runs, poses, data, sections, assets)] + sections


def _swap_in(tmp: Path, dest: Path, names: list[str]) -> None:
    """Move tmp/<name> over dest/<name> for each name, in order, by renames."""
    for name in names:
        target, old = dest / name, dest / f".{name}.old"
        if target.is_dir():
            shutil.rmtree(old, ignore_errors=True)
            target.rename(old)
        os.replace(tmp / name, target)
        shutil.rmtree(old, ignore_errors=True)
