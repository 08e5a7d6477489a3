"""Checkpoints: ckpt/epoch_NNN.npz, plain numeric arrays (np.savez, no pickles), written atomically.

What one holds, by key:
- field.*: the field's parameters (Field.state); opt.KEY.t / .m / .v: Adam's state of each parameter
  (radiance.train.optim); background, exposure: the trainer's own learned parameters, when fitted;
- epoch, step, elapsed_s (training seconds) and tally.*: the epoch's running sums (records.EpochTally),
  so a resume can finish a cut-short epoch and measure its record again;
- geometry.*: where the model's field lies (Model.geometry: box, NDC space, background grid);
- scene.*: the capture without its pixels (radiance.train.scene: every camera's pose and intrinsics,
  near/far bounds, bbox, known background, scene frame, dataset folder and format);
- config: the run's resolved config, as UTF-8 JSON bytes.
With geometry and scene a run renders without its dataset; checkpoints written before they existed are
read with the dataset's (radiance.train.run).
"""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np
from drjit.opt import Adam

from radiance.errors import InputError
from radiance.files import atomic_path, os_error
from radiance.train.model import Model
from radiance.train.optim import EXTRA_KEYS, load_moments, make_optimizer, moment_arrays
from radiance.train.records import EpochTally
from radiance.train.scene import Scene, scene_state, text_array


def subset(state: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    """The arrays of ``state`` whose keys start with ``prefix``, keyed without it."""
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def save_checkpoint(path: Path, model: Model, opt: Adam, epoch: int, step: int, elapsed_s: float,
                    tally: EpochTally | None = None, scene: Scene | None = None) -> None:
    """Write the model's parameters, the optimizer's state, the counters and what renders the run (see the
    module docstring) to ``path`` atomically; InputError naming the file on a full disk or a write error."""
    arrays = {f"field.{k}": v for k, v in model.field.state(opt).items()}
    arrays.update(moment_arrays(opt))
    arrays.update({key: np.asarray(opt[key]) for key in EXTRA_KEYS if key in opt})
    arrays.update({f"geometry.{k}": np.asarray(v) for k, v in model.geometry().items()})
    if scene is not None:
        arrays.update({f"scene.{k}": v for k, v in scene_state(scene).items()})
    if tally is not None:
        arrays.update(tally.as_state())
    arrays.update(epoch=np.array(epoch), step=np.array(step), elapsed_s=np.array(elapsed_s),
                  config=text_array(model.cfg.to_json()))
    odd = sorted(k for k, a in arrays.items() if a.dtype.kind not in "biuf")
    if odd:  # refused before the file is opened (np.savez's allow_pickle=False would leave a partial temp file)
        raise TypeError(f"checkpoint entries {', '.join(odd)} are not numeric arrays; checkpoints hold plain "
                        "arrays only")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise os_error(exc, path.parent) from None
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, allow_pickle=False, **arrays)


def load_checkpoint(path: Path) -> dict[str, np.ndarray]:
    """Arrays of a checkpoint; InputError naming the file when it is missing, corrupt or holds non-finite
    values (a diverged fit would render as a blank image)."""
    if not path.is_file():
        raise InputError(f"checkpoint {path} is missing; run `radiance fit` first (or pick another --epoch)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            state = {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile/ValueError/OSError: any unreadable file is the same problem
        raise InputError(f"checkpoint {path} is corrupt ({type(exc).__name__}); delete it and resume "
                         "from an earlier epoch") from None
    bad = sorted(k for k, a in state.items() if a.dtype.kind == "f" and not np.isfinite(a).all())
    if bad:
        raise InputError(f"checkpoint {path} holds non-finite values ({', '.join(bad[:3])}); the fit diverged "
                         "there: delete it and resume from an earlier epoch")
    return state


def restore(model: Model, state: dict, background, path: Path) -> Adam:
    """Load the field's parameters and an optimizer with its moments from checkpoint arrays (read from
    ``path``); InputError naming the file when they do not fit the model."""
    try:
        params = model.field.params_from_state(subset(state, "field."))
        missing = [key for key in ("step", "elapsed_s") if key not in state]
        if missing:
            raise KeyError(", ".join(missing))
        opt = make_optimizer(model, params, background)
        for key in EXTRA_KEYS:
            if key in state:
                opt[key] = mi.Float(state[key])
        load_moments(opt, state)
    except InputError as exc:  # the field's own one-line reason
        raise InputError(f"checkpoint {path}: {exc}") from None
    except (KeyError, ValueError) as exc:
        raise InputError(f"checkpoint {path} does not match this run's config ({exc}); delete it to resume "
                         "from an earlier epoch") from None
    return opt
