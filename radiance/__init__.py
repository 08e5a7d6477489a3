"""radiance: photos -> poses -> voxel-grid radiance field -> renders, on Mitsuba 3 and Dr.Jit."""

__version__ = "0.1.0"
