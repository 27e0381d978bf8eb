"""The package's version, read from its installed metadata (pyproject.toml)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ["__version__"]

try:
    __version__ = version("dcl_sym")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"
