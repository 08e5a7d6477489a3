"""Where a training step's time goes, on a fitted run's checkpoint (steady state).

Prints seconds per step, density and colour samples per ray, the occupied fraction, the most expensive
kernels (Dr.Jit's kernel history), where a step's time goes (the same steps again, each phase waited for:
the march, recording the cells a batch touches, the rest of the forward pass, the backward pass, the
optimizer), the cells each grid's lookups touch, the density samples of the box and of the background
grid (and those marched, before early ray termination), the opacity's quartiles, and how many colour
samples each weight threshold would keep.

    .venv/bin/python benchmarks/fit_profile.py out/bench/fit_speed [--batch-rays 4096] [--steps 4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from radiance import backend


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--batch-rays", type=int, default=4096)
    p.add_argument("--steps", type=int, default=4)
    args = p.parse_args()
    backend.use_variant("cpu")
    import drjit as dr
    import mitsuba as mi

    from radiance.train.fit import train_step
    from radiance.train.rays import training_rays
    from radiance.train.run import load_run, open_run
    from radiance.train.scene import resolve_background

    cfg, ds = load_run(args.run)
    run = open_run(args.run, None, cfg, ds)
    field, opt = run.model.field, run.opt
    background = resolve_background(cfg, run.scene)
    rays = training_rays(ds)
    perm = mi.UInt32(np.random.default_rng(0).permutation(rays.count).astype(np.uint32))
    n = args.batch_rays

    def step(i):
        loss, out = train_step(run.model, opt, rays, perm, i * n, n, i, background)
        loss.numpy()
        return out

    for i in range(2):  # warm-up: compile
        step(i)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    blas = BlasClock(dr)
    t0 = time.perf_counter()
    for i in range(2, 2 + args.steps):
        out = step(i)
    per_step = (time.perf_counter() - t0) / args.steps
    history = blas.kernels + dr.kernel_history()
    blas.stop()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    print(f"{per_step:.3f} s/step, {n / per_step:.0f} rays/s; per ray: {out.n_density / n:.1f} density samples, "
          f"{out.n_color / n:.1f} colour samples; occupied {field.occupancy.mean():.3f}; grid {field.res}")
    total = sum(k.get("execution_time", 0.0) for k in history) / args.steps
    blas_ms = 1e3 * blas.seconds / args.steps
    host = 1e3 * per_step - total - blas_ms
    print(f"{out.n_density / per_step / 1e6:.2f} M density samples/s (forward + backward + Adam)")
    print(f"kernels per step {len(history) / args.steps:.0f}, kernel time {total:.0f} ms/step, decoder BLAS "
          f"{blas_ms:.0f} ms/step, host (tracing, Python, launches) {host:.0f} ms/step = "
          f"{100 * host / (1e3 * per_step):.0f}% of the step; largest kernels:")
    for k in sorted(history, key=lambda k: -k.get("execution_time", 0.0))[:6]:
        print(f"  {k.get('execution_time', 0.0):7.1f} ms  {k.get('size')} lanes  {k.get('operation_count')} ops")
    phases = PhaseClock(dr, run.model)
    for i in range(2 + args.steps, 2 + 2 * args.steps):
        phases.step(lambda: step(i))
    phases.stop()
    print(phases.report(args.steps))
    print_thresholds(field, rays, n)


class BlasClock:
    """Wraps the BLAS decoder's passes (field.mlp._BlasMLP) to time their numpy work: each pass's wall time
    less the Dr.Jit kernels it launched (read from the kernel history, kept in ``kernels``)."""

    def __init__(self, dr):
        from radiance.field.mlp import _BlasMLP

        self.dr, self.cls, self.seconds, self.kernels = dr, _BlasMLP, 0.0, []
        self.saved = {"eval": _BlasMLP.eval, "backward": _BlasMLP.backward}
        clock, fwd, bwd = self, _BlasMLP.eval, _BlasMLP.backward

        def eval(self, params, inputs, shapes, needs_grad, backward, workspace):  # Dr.Jit reads the names
            return clock.timed(fwd, self, params, inputs, shapes, needs_grad, backward, workspace)

        def backward(self):
            return clock.timed(bwd, self)

        _BlasMLP.eval, _BlasMLP.backward = eval, backward

    def timed(self, method, *args):
        self.kernels += self.dr.kernel_history()
        t0 = time.perf_counter()
        result = method(*args)
        inside = self.dr.kernel_history()
        self.kernels += inside
        self.seconds += time.perf_counter() - t0 - sum(k.get("execution_time", 0.0) for k in inside) / 1e3
        return result

    def stop(self) -> None:
        for name, method in self.saved.items():
            setattr(self.cls, name, method)


class PhaseClock:
    """Times a step's phases, waiting for Dr.Jit's kernels at each boundary (so the step runs a little
    slower than unwatched): the march and the cell records (field.grid's march functions and
    field.cells.TouchedCells.record, wrapped), the rest of the forward pass (to the model's total loss), the
    backward pass, the optimizer's step; and the cells each grid's lookups touched."""

    def __init__(self, dr, model):
        import radiance.field.grid as grid
        from radiance.field.cells import TouchedCells
        from radiance.train.optim import SparseAdam

        self.dr, self.model, self.seconds, self.cells = dr, model, {}, {}
        self.saved = [(grid, "march", grid.march), (grid, "march_unbounded", grid.march_unbounded),
                      (TouchedCells, "record", TouchedCells.record), (SparseAdam, "step", SparseAdam.step)]
        names = {"march": "march", "march_unbounded": "march", "record": "cell records", "step": "optimizer"}
        for owner, name, method in self.saved:
            setattr(owner, name, self.timed(method, names[name]))
        self.total_loss = model.total_loss
        model.total_loss = self.timed(self.total_loss, "loss")

    def timed(self, method, phase: str):
        clock = self

        def wrapper(*args, **kwargs):
            if phase == "optimizer":  # the backward pass's gradients, evaluated before the optimizer's clock
                opt = args[0]
                for key, touched in opt.touched.by_key.items():
                    clock.cells[key] = clock.cells.get(key, 0) + touched.count
                clock.dr.eval([clock.dr.grad(t.values) for t in opt.touched.by_key.values()],
                              [clock.dr.grad(entry[0]) for entry in opt.state.values()])
            clock.wait()
            t0 = time.perf_counter()
            result = method(*args, **kwargs)
            clock.dr.eval(result)
            clock.wait()
            now = time.perf_counter()
            if phase == "loss":  # the forward pass ends with the loss
                clock.forward_end = now
                return result
            if phase == "optimizer":  # the backward pass ends where the optimizer starts
                clock.backward_end = t0
            clock.seconds[phase] = clock.seconds.get(phase, 0.0) + now - t0
            return result

        return wrapper

    def wait(self) -> None:
        self.dr.sync_thread()

    def step(self, run) -> None:
        self.wait()
        t0 = time.perf_counter()
        run()
        self.seconds["step"] = self.seconds.get("step", 0.0) + time.perf_counter() - t0
        self.seconds["forward"] = self.seconds.get("forward", 0.0) + self.forward_end - t0
        self.seconds["backward"] = self.seconds.get("backward", 0.0) + self.backward_end - self.forward_end

    def stop(self) -> None:
        for owner, name, method in self.saved:
            setattr(owner, name, method)
        self.model.total_loss = self.total_loss

    def report(self, steps: int) -> str:
        ms = {k: 1e3 * v / steps for k, v in self.seconds.items()}
        rest = ms["forward"] - ms.get("march", 0.0) - ms.get("cell records", 0.0)
        return (f"phases, each waited for ({ms['step']:.0f} ms/step): march {ms.get('march', 0.0):.0f} ms, "
                f"cell records {ms.get('cell records', 0.0):.0f} ms, rest of the forward pass {rest:.0f} ms, "
                f"backward {ms['backward']:.0f} ms, optimizer {ms['optimizer']:.0f} ms\ncells touched per step: "
                + ", ".join(f"{key} {count / steps / 1e3:.0f}k" for key, count in self.cells.items()))


def print_thresholds(field, rays, n: int) -> None:
    """Per ray of a random batch, through the field's own march: density samples, the box's and the
    background's, the opacity's quartiles, and for several weight thresholds the colour samples kept and
    the weight mass left out."""
    import drjit as dr
    import mitsuba as mi

    from radiance.field.volume import ndc_rays

    ids = mi.UInt32(np.random.default_rng(1).choice(rays.count, n).astype(np.uint32))
    o, d = dr.gather(mi.Array3f, rays.origins, ids), dr.gather(mi.Array3f, rays.dirs, ids)
    if field.ndc is not None:
        nd = ndc_rays(field.ndc, o, d)
        o, d = nd.origins, nd.dirs
    with dr.suspend_grad():
        s, _, _, w = field.march_weights(o, d, dr.full(mi.Float, 0.5, n))
        marched = dr.width(field.march_weights(o, d, dr.full(mi.Float, 0.5, n), stop_early=False)[0].ray)
    w, ray = np.asarray(w), np.asarray(s.ray)
    outer = np.asarray(s.outer) if field.outer else np.zeros(len(w), bool)
    quartiles = np.percentile(np.bincount(ray, weights=w, minlength=n), [25, 50, 75])
    print(f"density samples/ray {len(w) / n:.1f} (box {(~outer).sum() / n:.1f}, background {outer.sum() / n:.1f}) "
          f"of {marched / n:.1f} marched (the rest behind where the ray turned opaque); opacity quartiles {quartiles[0]:.2f} / {quartiles[1]:.2f} / {quartiles[2]:.2f}")
    for threshold in (1e-4, 1e-3, 3e-3, 1e-2):
        keep = w > threshold
        print(f"weight > {threshold:g}: {keep.sum() / n:5.1f} colour samples/ray (background "
              f"{(keep & outer).sum() / n:.1f}), weight mass left out {w[~keep].sum() / n:.4f} per ray")


if __name__ == "__main__":
    main()
