"""Biped Workbench server: the science as pure functions, and the HTTP shell around it."""

from importlib import metadata

try:
    __version__ = metadata.version("biped-workbench")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
