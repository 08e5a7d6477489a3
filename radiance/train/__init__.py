"""Training: setup of a fit, checkpoints, metrics records and the optimisation loop."""
