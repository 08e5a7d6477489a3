"""NeRF's positional encoding of points and directions, in the two feature orders the fields use.

gamma(x) = [x, sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)] (the reference code's formula:
no pi factor). The order of the features is part of a trained network: its first layer's weights are
laid out, and initialised from a seed, in that order, so a field keeps the order it was made with.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi


def positional_encoding(x: list[mi.Float], freqs: int, interleaved: bool = False) -> list[mi.Float]:
    """The positional encoding of C components x (Floats of width N): C * (1 + 2 freqs) Floats.

    First x itself, then, for k < freqs, the sines and cosines of 2^k x:
    grouped (interleaved=False, the NeRF reference code's order, MlpField's): sin(2^k x_0), ...,
    sin(2^k x_C-1), cos(2^k x_0), ..., cos(2^k x_C-1);
    interleaved (VoxelField's view directions): sin(2^k x_0), cos(2^k x_0), sin(2^k x_1), cos(2^k x_1), ...
    """
    out = list(x)
    for k in range(freqs):
        scaled = [2.0 ** k * c for c in x]
        if interleaved:
            out += [f(c) for c in scaled for f in (dr.sin, dr.cos)]
        else:
            out += [dr.sin(c) for c in scaled] + [dr.cos(c) for c in scaled]
    return out
