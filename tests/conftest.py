"""Selects the CPU Mitsuba variant before any test module imports drjit-using code."""

from radiance import backend

backend.use_variant("cpu")
