"""Biped Workbench server: the science as pure functions, and the HTTP shell around it."""

import os
from importlib import metadata

# Pinocchio's RNEA runs on OpenMP threads (server/dynamics.py). libgomp's workers spin for
# a while after every parallel region by default, which on a busy server takes CPU from
# the threads serving other students; passive workers sleep at once. libgomp reads this
# when pinocchio loads it, so it is set before any module of the package imports pinocchio.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    __version__ = metadata.version("biped-workbench")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
