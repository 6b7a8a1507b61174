"""Where the data shipped with glaresim lives: the scene specs (``scenes``) and the DRM weights (``models``).

The repository's top-level ``scenes/`` and ``models/`` folders are the source. A wheel carries them inside
the package, as ``glaresim/_shipped/scenes`` and ``glaresim/_shipped/models`` (setup.py maps the folders
there), so an installed glaresim finds them without the checkout; a plain checkout or an editable install
has no ``_shipped`` folder and uses the repository's folders next to the ``glaresim`` package.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["GLASS_HEAD_FILE", "SHIPPED_NAMES", "shipped_dir", "shipped_glass_head"]

SHIPPED_NAMES = ("scenes", "models")
"""The shipped data folders."""

GLASS_HEAD_FILE = "glass.safetensors"
"""The shipped glass head's file name in ``models`` (issue 42)."""


def shipped_dir(name: str) -> Path:
    """The folder of shipped data ``name`` ('scenes' or 'models'): the installed copy, else the checkout's.

    Raises:
        ValueError: ``name`` is not one of :data:`SHIPPED_NAMES`.
    """
    if name not in SHIPPED_NAMES:
        msg = f"shipped data is one of {SHIPPED_NAMES}, got {name!r}"
        raise ValueError(msg)
    package = Path(str(resources.files("glaresim")))
    installed = package / "_shipped" / name
    if installed.is_dir():
        return installed
    return package.resolve().parent / name


def shipped_glass_head() -> Path:
    """``models/glass.safetensors``, the default glass head, whether or not it exists (torch-free, so the CLI
    and the pipeline name it without loading the network)."""
    return shipped_dir("models") / GLASS_HEAD_FILE
