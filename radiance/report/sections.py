"""The report's sections, each a function of the records ``radiance.report.sources`` reads: capture,
poses, training, results, comparison, and the summary that opens the page. A section whose files are
missing is None (left out, heading and all)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from radiance.report import figures
from radiance.report.assets import Assets, display_width, fit_width, uint8
from radiance.report.epochs import progress, table_records
from radiance.report.markdown import markdown_blocks
from radiance.report.page import Contents, Image, Para, Row, Section, Table
from radiance.report.sources import PosesFiles, RunFiles, model_rows, read_json

GIF_CAPTION = "the fitted scene along the render camera path (render/orbit.gif)"


def _num(value, digits: int) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _cell(value) -> str:
    if isinstance(value, float):
        return _num(value, 4 if abs(value) < 1 else 2)
    return "" if value is None else str(value)


def flatten(config: dict, prefix: str = "") -> dict[str, str]:
    """{'fit.lr_grid': '0.1', ...} of a (two-level) config dict."""
    out = {}
    for key, value in config.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = json.dumps(value) if isinstance(value, (list, tuple, type(None))) else str(value)
    return out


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
        sheet = figures.contact_sheet_arrays([uint8(im) for im in data.images], list(data.names))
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
    chosen = (run.config.get("field") or {}).get("box")
    if chosen:
        rows.append(("box the fit chose", " .. ".join("(" + ", ".join(f"{v:.3g}" for v in c) + ")"
                                                      for c in (chosen[:3], chosen[3:]))
                     + " (shrunk to the object after the coarse stage; config.json)"))
    if not rows:
        return None
    return Section("Poses", (Table(("", ""), tuple(rows)),))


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
                cells.append(assets.png(f"{tag}_view{i}_truth.png", uint8(data.images[names.index(v["source"])]),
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
        blocks.append(assets.copy(f"{run.label}_orbit.gif", gif, GIF_CAPTION, fit_width(gif)))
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
                    blocks.append(assets.copy(f"compare_{src.name}", src, block.alt, display_width(src)))
            else:
                blocks.append(block)
    rows = model_rows(read_json(compare / "summary.json", "re-run `radiance compare`"))
    if rows and not any(isinstance(b, Table) for b in blocks):
        keys = [k for k in dict.fromkeys(k for r in rows for k in r)
                if all(not isinstance(r.get(k), (dict, list)) for r in rows)]
        blocks.append(Table(tuple(keys), tuple(tuple(_cell(r.get(k)) for k in keys) for r in rows)))
    for png in sorted(compare.glob("*.png")):
        if png.resolve() not in assets.copied:
            blocks.append(assets.copy(f"compare_{png.name}", png, png.stem.replace("_", " "), display_width(png)))
    return Section("Comparison", tuple(blocks)) if blocks else None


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
    top = Row((assets.copy("orbit.gif", gif, GIF_CAPTION, fit_width(gif)), table)) if gif.is_file() \
        else table
    return Section("Summary", (top, Contents(tuple(s.title for s in sections))))
