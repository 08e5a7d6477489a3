"""Field: what rendering and checkpoints need of a radiance field (VoxelField, MlpField, or any new one)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    import mitsuba as mi

    from radiance.field.volume import RayOutput


class Field(Protocol):
    """A radiance field over a world box whose parameters live outside it, in an optimizer.

    The optimizer (a dict-like of Dr.Jit arrays keyed by parameter name) owns the parameters; ``load`` hands
    their current values to the field before a render; ``state`` / ``params_from_state`` convert them to and
    from plain numpy arrays for checkpoints.
    """

    @property
    def center(self) -> np.ndarray:
        """(3,) float64 world-space centre of the modelled region (render paths circle it)."""

    def initial_params(self) -> dict:
        """Parameter name -> Dr.Jit array of an untrained field."""

    def load(self, params) -> None:
        """Take the current parameter values (a mapping such as the optimizer) for the next render."""

    def render(self, origins: mi.Array3f, dirs: mi.Array3f, jitter: mi.Float, background: mi.Array3f) -> RayOutput:
        """Colour, opacity and depth of n_rays world-space rays (unit dirs); jitter: Float (n_rays,) in [0, 1)
        seeds sample offsets while training; background: Array3f of width 1 or n_rays, behind the field."""

    def state(self, params) -> dict[str, np.ndarray]:
        """Plain numeric arrays that rebuild the field's parameters (and any state the field derives)."""

    def params_from_state(self, state: dict[str, np.ndarray]) -> dict:
        """Parameters from ``state``'s arrays; KeyError for a missing array, ValueError for a wrong shape."""
