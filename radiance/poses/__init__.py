"""Photos -> camera poses: photo intake, COLMAP structure-from-motion stages, COLMAP model I/O."""
