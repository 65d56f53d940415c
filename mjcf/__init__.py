"""MJCF models of the compass walker, shipped as package data."""

from importlib.resources import files


def path(name: str = "compass_walker.xml") -> str:
    """Filesystem path of a bundled MJCF file (works from an installed package)."""
    return str(files(__name__) / name)
