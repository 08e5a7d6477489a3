"""Radiance fields (voxel grid, MLP NeRF) and the ray marching and compositing they share."""
