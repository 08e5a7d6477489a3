"""Trilinear lookups in flat voxel grids, and the cells a training batch touches.

A grid is a flat Float of (Z, Y, X, C) values at cell centres, row-major; a lookup at a point of the
unit cube blends the 8 nearest cell centres, clamped at the border (Dr.Jit's texture convention).

Training updates only what a batch touched. ``TouchedCells.lookup`` finds the distinct cells under a
batch's lookups (no pass over the rest of the grid: each corner writes its lane number into a persistent
``owner`` array, and the lane that reads its own number back keeps the cell), gathers their values into
a small Float with gradients on, and looks the samples up in it. Backpropagation then fills a gradient
of those K x C values only, and the optimizer (train.optim.SparseAdam) updates those entries alone:
no dense gradient is allocated, and no Adam pass runs over empty space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import drjit as dr
import mitsuba as mi


@dataclass
class Corners:
    """The 8 cells under each lookup: flat cell indices and trilinear weights (8 UInt32s, 8 Floats)."""

    index: list[mi.UInt32]
    weight: list[mi.Float]


def corners(u: mi.Point3f, shape: tuple[int, int, int]) -> Corners:
    """The cells around unit-cube points u in a (Z, Y, X) grid, cell-centred and clamped."""
    _, ny, nx = shape
    return _corners(u, shape, lambda ix, iy, iz: (iz * ny + iy) * nx + ix)


HASH_PRIMES = (1, 2654435761, 805459861)  # instant-ngp's spatial hash


def hashed_corners(u: mi.Point3f, res: int, slots: int) -> Corners:
    """The cells around unit-cube points u in a virtual res^3 grid stored in ``slots`` rows (a power of
    two): row-major indices when the grid fits, else instant-ngp's spatial hash of the cell, so that
    cells share rows (a collision blends their values; the cells a batch sees most win the gradient)."""
    if res ** 3 <= slots:
        return corners(u, (res, res, res))
    mask = slots - 1
    px, py, pz = HASH_PRIMES
    return _corners(u, (res, res, res), lambda ix, iy, iz: ((ix * px) ^ (iy * py) ^ (iz * pz)) & mask)


def _corners(u: mi.Point3f, shape: tuple[int, int, int], index) -> Corners:
    """The 8 cells around u (cell-centred, clamped to the (Z, Y, X) ``shape``), numbered by index(ix, iy, iz)."""
    axes = []
    for coord, n in zip((u.x, u.y, u.z), shape[::-1]):
        x = dr.clip(coord, 0.0, 1.0) * n - 0.5
        lo = dr.floor(x)
        frac = x - lo
        i0 = mi.UInt32(dr.clip(mi.Int32(lo), 0, n - 1))
        i1 = mi.UInt32(dr.clip(mi.Int32(lo) + 1, 0, n - 1))
        axes.append(((i0, 1.0 - frac), (i1, frac)))
    cells, weight = [], []
    for iz, wz in axes[2]:
        for iy, wy in axes[1]:
            for ix, wx in axes[0]:
                cells.append(index(ix, iy, iz))
                weight.append(wz * wy * wx)
    return Corners(cells, weight)


def owned(flat):
    """An evaluated copy of the flat array ``flat`` in memory Dr.Jit allocated. An array that wraps numpy's
    memory is gathered one float at a time (Dr.Jit cannot rely on its alignment for packet loads): measured
    12x slower for contiguous 4-float gathers, 2.4x for random ones; grids and moments from checkpoints
    come from numpy. Returns once the copy is made: the kernel runs asynchronously, and numpy may free or
    change its array as soon as this returns."""
    own = flat * dr.opaque(type(flat), 1.0)  # a copy Dr.Jit cannot elide
    dr.eval(own)
    dr.sync_thread()
    return own


def packet(channels: int):
    """(type, packets per cell) of a grid of ``channels`` channels: channels are gathered 4 at a time (one
    vector load and, backwards, one vector scatter) where 4 divides them, else one at a time."""
    return (mi.Vector4f, channels // 4) if channels % 4 == 0 else (mi.Float, channels)


def blend(values: mi.Float, channels: int, c: Corners, mode=dr.ReduceMode.Auto) -> list[mi.Float]:
    """Trilinear lookups of a flat (cells, channels) Float at the corners ``c`` (one Float per channel);
    ``mode``: how backpropagation adds into ``values`` (dr.gather's)."""
    kind, per_cell = packet(channels)
    out = [kind(0.0)] * per_cell
    for idx, w in zip(c.index, c.weight):
        base = idx * per_cell
        for j in range(per_cell):
            out[j] = dr.fma(w, dr.gather(kind, values, base + j, mode=mode), out[j])
    return [v for group in out for v in group] if kind is mi.Vector4f else out


@dataclass
class Touched:
    """What one lookup of a training step touched: ``cells`` (UInt32 (capacity,)) the distinct cells, the
    first ``count`` valid; ``values`` (Float (capacity x channels,)) their values, gradients on, laid out
    as the grid's rows. The capacity only grows (kernels that scatter into ``values`` bake its size)."""

    cells: mi.UInt32
    count: int
    channels: int
    values: mi.Float


@dataclass
class TouchedCells:
    """The grids' cells touched in the step in progress, by parameter name (filled by lookups, read and
    cleared by the optimizer); one persistent ``owner`` array per grid size and a capacity per name."""

    by_key: dict[str, Touched] = field(default_factory=dict)
    owners: dict[int, mi.UInt32] = field(default_factory=dict)
    capacity: dict[str, int] = field(default_factory=dict)

    def lookup(self, key: str, grid: mi.Float, channels: int, c: Corners) -> list[mi.Float]:
        """Trilinear lookups (as ``blend``) of parameter ``key``'s flat grid, differentiable through the
        touched cells' values only, recorded under ``key`` (one lookup per key and step)."""
        local, values = self.record(key, grid, channels, c)
        # Expand: each thread adds into its own copy of the (small) values, then the copies are summed
        return blend(values, channels, local, mode=dr.ReduceMode.Expand)

    def record(self, key: str, grid: mi.Float, channels: int, c: Corners) -> tuple[Corners, mi.Float]:
        """Record the distinct cells under corners ``c`` of ``key``'s flat grid: returns the corners
        renumbered into the touched cells' slots and those cells' values (gradients on)."""
        if key in self.by_key:
            raise RuntimeError(f"{key} was looked up twice in one step; look it up once, at all points")
        cells = dr.width(grid) // channels
        owner = self.owners.get(cells)
        if owner is None:
            owner = self.owners[cells] = dr.zeros(mi.UInt32, cells)
        # each sample's corners one after another: the winning lanes, hence the slots, follow the rays, so a
        # ray's cells lie close together in the touched values and its gradients' adds hit the cache
        flat = _interleave(c.index)
        lane = dr.arange(mi.UInt32, dr.width(flat))
        dr.scatter(owner, lane, flat)  # the writes to a cell race; one lane wins
        dr.eval(owner)
        unique = dr.gather(mi.UInt32, flat, dr.compress(dr.gather(mi.UInt32, owner, flat) == lane))
        count = dr.width(unique)
        dr.scatter(owner, dr.arange(mi.UInt32, count), unique)  # owner[cell] = the cell's slot
        dr.eval(owner)
        local = Corners([dr.gather(mi.UInt32, owner, idx) for idx in c.index], c.weight)
        if count > self.capacity.get(key, 0):
            self.capacity[key] = -(-int(count * 1.25) // 4096) * 4096
        capacity = self.capacity[key]
        slots = dr.arange(mi.UInt32, capacity)
        cells_all = dr.gather(mi.UInt32, unique, slots, slots < dr.opaque(mi.UInt32, count))
        kind, per_cell = packet(channels)
        rows = dr.arange(mi.UInt32, capacity * per_cell)
        row_valid = rows < dr.opaque(mi.UInt32, count * per_cell)
        values = dr.zeros(mi.Float, capacity * channels)
        dr.scatter(values, dr.gather(kind, grid, dr.gather(mi.UInt32, cells_all, rows // per_cell) * per_cell
                                     + rows % per_cell, row_valid), rows, row_valid)
        dr.eval(cells_all, values)
        dr.enable_grad(values)
        self.by_key[key] = Touched(cells_all, count, channels, values)
        return local, values


def _interleave(arrays: list[mi.UInt32]) -> mi.UInt32:
    """The arrays' elements interleaved (equal widths): a[0][0], a[1][0], ..., a[0][1], a[1][1], ..."""
    n, k = dr.width(arrays[0]), len(arrays)
    out = dr.empty(mi.UInt32, n * k)
    base = dr.arange(mi.UInt32, n) * k
    for j, a in enumerate(arrays):
        dr.scatter(out, a, base + j)
    return out
