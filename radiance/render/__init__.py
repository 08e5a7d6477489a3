"""`radiance render`: held-out views, depth, error images and camera-path videos of a fitted run."""
