"""Build hook for the parts pyproject.toml cannot say: ship the data folders inside the wheel.

The repository's top-level ``scenes/`` and ``models/`` are the source of the shipped scene specs and DRM
weights; the wheel carries them as ``glaresim/_shipped/scenes`` and ``glaresim/_shipped/models``, where
``glaresim.shipped.shipped_dir`` finds them (a checkout or an editable install uses the top-level folders).
Everything else (metadata, dependencies, entry points) is in pyproject.toml.
"""

from setuptools import find_packages, setup

SHIPPED = {"glaresim._shipped.scenes": "scenes", "glaresim._shipped.models": "models"}
"""Package of the installed copy -> the repository folder it is built from."""

setup(
    packages=[*find_packages(include=["glaresim", "glaresim.*", "pipeline", "pipeline.*"]), *SHIPPED],
    package_dir=SHIPPED,
    package_data={"glaresim._shipped.scenes": ["*.yaml"],
                  "glaresim._shipped.models": ["drm.safetensors", "MODEL_CARD.md"]},
)
